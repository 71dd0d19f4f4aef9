"""A fingerprint of the vectorized env: what a few envs return over 30 seeded steps, saved to
compare one version of the code with another bit for bit.

    PYTHONPATH=CHECKOUT python tools/env_fingerprint.py save /tmp/env_before
    PYTHONPATH=CHECKOUT python tools/env_fingerprint.py compare /tmp/env_before

(PYTHONPATH picks the checkout whose env is fingerprinted: a script's own folder, not the
working directory, comes first on its path.)
Each case builds an env from flat settings (`make(task, **settings)`, the form presets and
checkpoints store), resets it with a fixed seed and steps it with fixed pseudo-random actions
(out-of-range ones throughout, a NaN action at step 3), recording the observations, rewards,
raw reward terms, terminated / truncated, the info counts and masks, the episode tracker's
records and the env's state at the end. `compare` rebuilds every case and asks torch.equal of
every tensor (and == of everything else).
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

STEPS = 30

CASES = {
    "hoverfly_goal_extended": dict(task="goal", num_envs=6, species=("hoverfly",), action_set="extended"),
    "morpho_goal_shipped": dict(task="goal", num_envs=6, species=("morpho",), action_set="extended",
                                latches_per_wingbeat={"morpho": 2}, control_wingbeats={"morpho": 0.5},
                                observe_phase=True, approach_floor_body_lengths=1.0,
                                rewards={"goal": 1.0, "kinematic": 0.02, "dynamics": 0.0001,
                                         "balance": 1e-08, "collision": 1.0, "alive": 1.0, "turn": 1.0,
                                         "approach": 1.0, "reach": 5.0}),
    "hoverfly_avoid_vision": dict(task="avoid", num_envs=4, species=("hoverfly",), action_set="extended",
                                  observe_time=True, end_at_target=True, image_size=16,
                                  episode_seconds={"hoverfly": 15.0}, goal_delta_m=3.0,
                                  rewards={"goal": 1.0, "kinematic": 0.02, "dynamics": 0.0001,
                                           "balance": 1e-08, "collision": 1.0, "alive": 1.0,
                                           "approach": 1.0, "reach": 5.0, "progress": 0.5, "finish": 2.0}),
    "paper_state_forward": dict(task="forward", num_envs=4, species=("hoverfly", "morpho"),
                                paper_state=True, observe_time=True, observe_target_velocity=True),
    "symmetric_hover_phase": dict(task="hover", num_envs=4, species=("morpho", "hoverfly"),
                                  action_set="symmetric", asymmetry_range=0.2, observe_phase=True,
                                  episode_seconds={"hoverfly": 0.2, "morpho": 0.5},
                                  spawn_speed_m_s={"morpho": 0.8}),
    "drosophila_track": dict(task="track", num_envs=4, species=("drosophila",), action_set="extended",
                             observe_target_velocity=True, rewards={"goal": 1.0, "alive": 1.0,
                                                                    "progress": 1.0, "turn": 0.5}),
    "goal_arrival": dict(task="goal", num_envs=4, species=("hoverfly",), end_at_target=True,
                         goal_radius_m=0.05,
                         rewards={"goal": 1.0, "alive": 1.0, "reach": 1.0, "finish": 2.0, "hold_turn": 1.0}),
    "glide_paper": dict(task="glide", num_envs=3, species=("morpho",), goal_fine_delta_body_lengths=0.0,
                        target_observation_max_m=0.0, reward_clip=None, max_speed_m_s=3.0),
}


def _clone(x):
    if torch.is_tensor(x):
        return x.detach().clone().cpu()
    if isinstance(x, dict):
        return {k: _clone(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(_clone(v) for v in x)
    return x


def run_case(settings: dict) -> dict:
    """Everything a case's env returns over STEPS steps (CPU copies)."""
    from taichi_insect.rl import make
    from taichi_insect.rl.env.success import EpisodeTracker

    env = make(**settings)
    n = env.num_envs
    tracker = EpisodeTracker(n, env.task, env.body_length_m(), env.max_steps, env.control_period_s(),
                             len(env.reward_names))
    gen = torch.Generator().manual_seed(1234)
    obs, _ = env.reset(seed=7)
    out = {"spaces": (str(env.single_observation_space), str(env.single_action_space)),
           "trim_action": _clone(env.trim_action), "max_steps": _clone(env.max_steps),
           "reset_obs": _clone(obs), "steps": [], "records": []}
    for k in range(STEPS):
        a = (torch.rand(n, env.single_action_space.shape[0], generator=gen, dtype=torch.float64) * 2.6 - 1.3)
        if k == 3:
            a[0, 1] = float("nan")
        a = a.to(env.device)
        obs, reward, term, trunc, info = env.step(a)
        out["steps"].append(_clone({"obs": obs, "reward": reward, "terminated": term, "truncated": trunc,
                                    "info": info}))
        rec = tracker.step(reward, info["reward_terms"], info["distance_m"], info["collision"], term, trunc,
                           info.get("arrived"), reached=info.get("reached"))
        out["records"].append(_clone(rec))
    out["state"] = _clone(env.get_state())
    out["tracker"] = _clone(tracker.state_dict())
    return out


ADDED_INFO = ("reached",)
"""info keys the env returns since the first fingerprints were taken (left out of the comparison)."""


def differences(a, b, where="") -> list:
    """Where two fingerprints differ (empty: identical, tensors by torch.equal)."""
    if torch.is_tensor(a) or torch.is_tensor(b):
        ok = torch.is_tensor(a) and torch.is_tensor(b) and a.dtype == b.dtype and a.shape == b.shape \
            and torch.equal(torch.nan_to_num(a), torch.nan_to_num(b)) \
            and torch.equal(torch.isnan(a) if a.is_floating_point() else a, torch.isnan(b)
                            if b.is_floating_point() else b)
        return [] if ok else [where]
    if isinstance(a, dict) and isinstance(b, dict):
        if where.endswith(".info"):
            b = {k: v for k, v in b.items() if k in a or k not in ADDED_INFO}
        if set(a) != set(b):
            return [f"{where} keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in differences(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{where} length"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"]


def main(argv):
    mode, folder = argv[1], Path(argv[2])
    names = argv[3:] or list(CASES)
    folder.mkdir(parents=True, exist_ok=True)
    bad = 0
    for name in names:
        got = run_case(CASES[name])
        path = folder / f"{name}.pt"
        if mode == "save":
            torch.save(got, path)
            print(f"{name}: saved {path}")
            continue
        diff = differences(torch.load(path, weights_only=False), got, name)
        bad += bool(diff)
        print(f"{name}: {'identical' if not diff else 'DIFFERS at ' + ', '.join(diff[:8])}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
