"""Strict JSON everywhere (taichi_insect/jsonio.py): what the package writes or prints parses with
a strict parser (no bare NaN or Infinity), a value that was not measured reads as null, and no
module writes JSON past the shared helper."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from taichi_insect import jsonio

PACKAGE = Path(__file__).resolve().parents[1] / "taichi_insect"


def test_non_finite_numbers_become_null_and_arrays_lists():
    value = {"a": float("nan"), "b": [1.0, float("inf")], "c": np.float32(2.5),
             "d": torch.tensor([1.0, math.nan]), "e": 3, "f": True,
             "g": (np.int64(4), -np.inf), "h": Path("x/y"), 5: None}
    text = jsonio.dumps(value)
    assert jsonio.loads_strict(text) == {"a": None, "b": [1.0, None], "c": 2.5, "d": [1.0, None], "e": 3,
                                         "f": True, "g": [4, None], "h": "x/y", "5": None}


def test_the_strict_parser_refuses_what_python_json_would_write():
    for bad in ('{"a": NaN}', "[Infinity]", "[-Infinity]"):
        with pytest.raises(ValueError, match="not strict JSON"):
            jsonio.loads_strict(bad)
    with pytest.raises(TypeError):  # an object json cannot hold is still an error, not a string
        jsonio.dumps({"a": object()})


def test_write_json_writes_strict_json(tmp_path):
    from taichi_insect.atomic import write_json

    path = write_json(tmp_path / "r.json", {"time_to_goal_s": float("nan"), "ok": np.float64(1.5)}, indent=1)
    assert jsonio.loads_strict(path.read_text()) == {"time_to_goal_s": None, "ok": 1.5}


def test_a_selection_without_any_success_writes_null_times(tmp_path, monkeypatch):
    """selection.json of candidates that never reached their goal: time_to_goal_s NaN -> null, and
    the record still reads back (the selection resumes from it)."""
    from taichi_insect.rl.recipes import selection

    stage = tmp_path / "stage"
    (stage / "checkpoints").mkdir(parents=True)
    for name in ("iteration_000001.pt", "latest.pt"):
        (stage / "checkpoints" / name).write_bytes(b"checkpoint")
    monkeypatch.setattr("taichi_insect.rl.ppo.checkpoint.load", lambda path: {"iteration": 2})
    judged = []

    def evaluate(path, **kw):
        judged.append(path.name)
        return {"success_rate": 0.0, "collision_rate": 1.0, "time_to_goal_s": float("nan")}
    monkeypatch.setattr("taichi_insect.rl.eval.evaluate.evaluate", evaluate)
    choice = selection.Selection(every_iterations=1, seed=5, episodes=2)
    out = selection.select_checkpoint(stage, choice)
    record = jsonio.loads_strict((stage / selection.SCORES).read_text())
    assert [s["time_to_goal_s"] for s in record["scores"]] == [None, None]
    assert record["selected"]["iteration"] == 2 and out.read_bytes() == b"checkpoint"
    assert selection.selected(stage, choice) == out
    judged.clear()
    selection.select_checkpoint(stage, choice)  # the record with its nulls is read back: nothing judged
    assert judged == []


def test_no_module_writes_json_past_the_shared_helper():
    """Every JSON file goes through atomic.write_json and every printed report through
    jsonio.dumps (both strict); a bare json.dump(s) elsewhere could write NaN again."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.name == "jsonio.py":
            continue
        for k, line in enumerate(path.read_text().splitlines(), 1):
            if re.search(r"\bjson\.dumps?\(", line):
                offenders.append(f"{path.relative_to(PACKAGE.parent)}:{k}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_rl_commands_print_strict_json_after_a_run_without_success(tmp_path, capsys):
    """`train --json` and `eval --json` of a tiny run (time to goal not measured: null)."""
    from taichi_insect.apps.rl_cli import main

    run = tmp_path / "run"
    assert main(["train", "--task", "altitude", "--num-envs", "2", "--total-timesteps", "8",
                 "--num-steps", "4", "--run-dir", str(run), "--no-progress", "--json"]) == 0
    jsonio.loads_strict(capsys.readouterr().out.strip().splitlines()[-1])
    assert main(["eval", str(run), "--episodes", "2", "--json"]) == 0
    res = jsonio.loads_strict(capsys.readouterr().out.strip().splitlines()[-1])
    assert "time_to_goal_s" in res
    assert jsonio.loads_strict((run / "config.json").read_text())
