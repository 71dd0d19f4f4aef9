"""The shipped policies load and fly (a regression check, not the training target)."""

import importlib.resources
from pathlib import Path

import pytest


def test_shipped_hoverfly_goal_policy_keeps_flying():
    from taichi_insect import backend
    from taichi_insect.rl.evaluate import evaluate

    path = Path(str(importlib.resources.files("taichi_insect") / "data" / "policies"
                    / "hoverfly_goal_extended.pt"))
    backend.ensure(precision="f32", arch="cpu")
    try:
        res = evaluate(path, episodes=16, seed=7)
    finally:
        backend.ensure(precision="f64", arch="cpu")
    assert res["termination_rate"] == 0.0 and res["collision_rate"] == 0.0
    assert res["success_rate"] > 0.1  # measured 0.47 over 256 episodes
    assert res["kinematics"]["hoverfly"]["amplitude_mean_deg"] == pytest.approx(100, abs=20)
