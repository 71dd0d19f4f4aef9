"""`export`: the deterministic policy as a torch.export program (and ONNX through torch's dynamo
exporter when `onnx` and `onnxscript` are installed) with the observation normalisation folded
in. No TorchScript (deprecated in torch 2.13).

Inputs: state (B, S) float32, the env's raw "state" observation; with vision also depth
(B, 1, H, W) float32 in [0, 1]. Output: action (B, A) in [-1, 1] (the Gaussian mean, clipped),
mapped by the env onto the species' amplitude and frequency ranges. A JSON file beside the
model records shapes, the action mapping and the checkpoint's counters.
"""

from __future__ import annotations

import contextlib
import copy
import io
import warnings
from pathlib import Path

import torch
from torch import nn

from taichi_insect.atomic import produce_atomically, write_json
from taichi_insect.rl.ppo.policy import Policy, load_env


class _Normalise(nn.Module):
    def __init__(self, norm):
        super().__init__()
        self.register_buffer("mean", norm.mean.float().clone())
        self.register_buffer("inv_std", (1.0 / torch.sqrt(norm.var + norm.eps)).float().clone())
        self.clip = norm.clip

    def forward(self, state):
        return torch.clamp((state - self.mean) * self.inv_std, -self.clip, self.clip)


class StatePolicy(nn.Module):
    def __init__(self, policy: Policy):
        super().__init__()
        self.norm, self.actor = _Normalise(policy.norm), copy.deepcopy(policy.model.actor)

    def forward(self, state):
        return torch.clamp(self.actor(self.norm(state)), -1.0, 1.0)


class VisionPolicy(StatePolicy):
    def forward(self, state, depth):
        return torch.clamp(self.actor(self.norm(state), depth), -1.0, 1.0)


def _export_quietly(fn):
    """Run an export step with torch's own internal deprecation notices and its exporter's
    log chatter silenced (they concern torch's internals, not this code)."""
    import logging

    quiet = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "torch._dynamo")]
    levels = [q.level for q in quiet]
    try:
        for q in quiet:
            q.setLevel(logging.ERROR)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=FutureWarning, module=r"(torch|copyreg|onnxscript)")
            # both inputs share the one batch dimension, which the exporter notes as a warning
            warnings.filterwarnings("ignore", message="# The axis name", category=UserWarning)
            warnings.filterwarnings("ignore", category=DeprecationWarning,
                                    module=r"(torch|copyreg|onnxscript)")
            with contextlib.redirect_stdout(io.StringIO()):
                return fn()
    finally:
        for q, level in zip(quiet, levels):
            q.setLevel(level)


def export(path, out_dir) -> dict:
    """Write the policy as a torch.export program (policy.pt2: torch.export.load(path).module()
    runs it) and, with the `onnx` and `onnxscript` packages, as ONNX through torch's current
    (dynamo) exporter, both with a dynamic batch dimension; the ONNX model is checked against
    the torch policy with onnxruntime when it is installed (the largest difference is recorded)."""
    out = Path(out_dir)
    env, data = load_env(path, num_envs=2)
    trained = Policy.load(path, env, data)  # refuses non-finite parameters
    space = env.single_observation_space
    vision = "depth" in space.spaces
    policy = (VisionPolicy if vision else StatePolicy)(trained).eval()
    example = (torch.zeros((2,) + space["state"].shape),)
    if vision:
        example += (torch.ones((2,) + space["depth"].shape),)
    names = ["state", "depth"][:len(example)]
    batch = torch.export.Dim("batch", min=1, max=2**20)
    dynamic = tuple({0: batch} for _ in example)
    with torch.no_grad():
        program = _export_quietly(lambda: torch.export.export(policy, example, dynamic_shapes=dynamic))
    out.mkdir(parents=True, exist_ok=True)
    pt2_path = out / "policy.pt2"
    produce_atomically(pt2_path, lambda tmp: torch.export.save(program, str(tmp)))
    result = {"torch_export": str(pt2_path), "inputs": {"state": list(space["state"].shape)},
              "action_dim": int(env.single_action_space.shape[0]), "task": data["task"],
              "iteration": int(data["iteration"]), "global_step": int(data["global_step"]),
              "action_mapping": ", ".join(getattr(env, "action_names", ("action",)))
                                + " in [-1, 1], mapped onto the wing commands as InsectVectorEnv documents"}
    if vision:
        result["inputs"]["depth"] = list(space["depth"].shape)
    try:
        import onnx
        import onnxscript  # noqa: F401  (torch's dynamo exporter needs it)
    except ImportError:
        result["onnx"] = ("not written: the `onnx` and `onnxscript` packages are not installed "
                          "(pip install onnx onnxscript, then rerun export)")
    else:
        onnx_path = out / "policy.onnx"
        with torch.no_grad():
            onnx_program = _export_quietly(lambda: torch.onnx.export(
                policy, example, input_names=names, output_names=["action"], dynamic_shapes=dynamic,
                dynamo=True))
        produce_atomically(onnx_path, lambda tmp: _export_quietly(lambda: onnx_program.save(str(tmp))))
        onnx.checker.check_model(onnx.load(str(onnx_path)))
        result["onnx"] = str(onnx_path)
        result["onnx_max_abs_difference"] = _check_onnx(onnx_path, policy, example, names)
    write_json(out / "policy.json", result)
    return result


def _check_onnx(onnx_path, policy, example, names):
    """The largest |ONNX - torch| action over a batch of random inputs, or None without
    onnxruntime."""
    try:
        import onnxruntime
    except ImportError:
        return None
    g = torch.Generator().manual_seed(0)
    inputs = [torch.randn((7,) + example[0].shape[1:], generator=g)]
    if len(example) > 1:
        inputs.append(torch.rand((7,) + example[1].shape[1:], generator=g))
    with torch.no_grad():
        want = policy(*inputs).numpy()
    session = onnxruntime.InferenceSession(str(onnx_path))
    got = session.run(None, {n: x.numpy() for n, x in zip(names, inputs)})[0]
    return float(abs(got - want).max())
