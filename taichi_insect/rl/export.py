"""`export`: the deterministic policy as TorchScript (and ONNX when the `onnx` package is
installed) with the observation normalisation folded in.

Inputs: state (B, S) float32, the env's raw "state" observation; with vision also depth
(B, 1, H, W) float32 in [0, 1]. Output: action (B, A) in [-1, 1] (the Gaussian mean, clipped),
mapped by the env onto the species' amplitude and frequency ranges. A JSON file beside the
model records shapes, the action mapping and the checkpoint's counters.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import torch
from torch import nn

from taichi_insect.rl.evaluate import checkpoint_env, load_policy


class _Normalise(nn.Module):
    def __init__(self, norm):
        super().__init__()
        self.register_buffer("mean", norm.mean.float().clone())
        self.register_buffer("inv_std", (1.0 / torch.sqrt(norm.var + norm.eps)).float().clone())
        self.clip = norm.clip

    def forward(self, state):
        return torch.clamp((state - self.mean) * self.inv_std, -self.clip, self.clip)


class StatePolicy(nn.Module):
    def __init__(self, model, norm):
        super().__init__()
        self.norm, self.actor = _Normalise(norm), copy.deepcopy(model.actor)

    def forward(self, state):
        return torch.clamp(self.actor(self.norm(state)), -1.0, 1.0)


class VisionPolicy(StatePolicy):
    def forward(self, state, depth):
        return torch.clamp(self.actor(self.norm(state), depth), -1.0, 1.0)


def export(path, out_dir) -> dict:
    out = Path(out_dir)
    env, data = checkpoint_env(path, num_envs=2)
    data, model, norm, _ = load_policy(path, env, data)  # refuses non-finite parameters
    out.mkdir(parents=True, exist_ok=True)
    space = env.single_observation_space
    vision = "depth" in space.spaces
    policy = (VisionPolicy if vision else StatePolicy)(model, norm).eval()
    example = (torch.zeros((2,) + space["state"].shape),)
    if vision:
        example += (torch.ones((2,) + space["depth"].shape),)
    with torch.no_grad():
        scripted = torch.jit.trace(policy, example)
    ts_path = out / "policy.ts.pt"
    scripted.save(str(ts_path))
    result = {"torchscript": str(ts_path), "inputs": {"state": list(space["state"].shape)},
              "action_dim": int(env.single_action_space.shape[0]), "task": data["task"],
              "iteration": int(data["iteration"]), "global_step": int(data["global_step"]),
              "action_mapping": ", ".join(getattr(env, "action_names", ("action",)))
                                + " in [-1, 1], mapped onto the wing commands as InsectVectorEnv documents"}
    if vision:
        result["inputs"]["depth"] = list(space["depth"].shape)
    try:
        import onnx
    except ImportError:
        result["onnx"] = ("not written: the `onnx` package is not installed "
                          "(pip install onnx, then rerun export)")
    else:
        onnx_path = out / "policy.onnx"
        names = ["state", "depth"][:len(example)]
        # dynamo=False: the TorchScript-based exporter needs only `onnx` (the dynamo one, torch's
        # default since 2.9, also needs `onnxscript`)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.onnx.export(policy, example, str(onnx_path), input_names=names, output_names=["action"],
                              dynamic_axes={k: {0: "batch"} for k in names + ["action"]}, dynamo=False)
        onnx.checker.check_model(onnx.load(str(onnx_path)))
        result["onnx"] = str(onnx_path)
    (out / "policy.json").write_text(json.dumps(result, indent=2))
    return result
