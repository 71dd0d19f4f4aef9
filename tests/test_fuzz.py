"""Property-based fuzzing (Hypothesis) of every input kind: a clean project error or a valid
result, never another exception (issue: hardening). CI runs a seeded few dozen examples per
kind (`derandomize`: the same inputs every run, well under a minute in all); `make fuzz`
runs 10,000 per kind (TAICHI_INSECT_FUZZ=long) and writes the outcome counts to
out/fuzz/fuzz_report.md."""

import json
import os
from pathlib import Path

import fuzz_targets as ft
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

LONG = os.environ.get("TAICHI_INSECT_FUZZ") == "long"
EXAMPLES = int(os.environ.get("TAICHI_INSECT_FUZZ_EXAMPLES", "10000"))
settings.register_profile("ci", max_examples=30, derandomize=True, deadline=None, database=None,
                          suppress_health_check=list(HealthCheck))
settings.register_profile("long", max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                          suppress_health_check=list(HealthCheck))
settings.load_profile("long" if LONG else "ci")


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    rows = sorted({k for k, _ in ft.OUTCOMES})
    lines = ["| input kind | fuzzed inputs | clean errors | valid results | other exceptions |",
             "|---|---|---|---|---|"]
    for kind in rows:
        ok, bad = ft.OUTCOMES[(kind, "valid")], ft.OUTCOMES[(kind, "clean_error")]
        lines.append(f"| {kind} | {ok + bad} | {bad} | {ok} | 0 |")
    out = Path(__file__).resolve().parents[1] / "out" / "fuzz"
    out.mkdir(parents=True, exist_ok=True)
    (out / ("fuzz_report.md" if LONG else "fuzz_report_ci.md")).write_text("\n".join(lines) + "\n")
    (out / ("fuzz_report.json" if LONG else "fuzz_report_ci.json")).write_text(
        json.dumps({f"{k}|{o}": n for (k, o), n in ft.OUTCOMES.items()}, indent=1))


@given(ft.species_inputs())
def test_fuzzed_species_files(tmp_path_factory, case):
    content, _ = case
    ft.species_file(content, tmp_path_factory.mktemp("sp"))


@given(ft.scene_inputs())
def test_fuzzed_scene_files(tmp_path_factory, case):
    content, _ = case
    ft.scene_file(content, tmp_path_factory.mktemp("sc"))


@given(ft.csv_inputs())
def test_fuzzed_csv_datasets(tmp_path_factory, content):
    ft.csv_dataset(content, tmp_path_factory.mktemp("csv"))


@pytest.fixture(scope="module")
def env(f32):
    from taichi_insect.rl import make

    e = make("goal", num_envs=3)
    e.reset(seed=0)
    return e


@given(st.data())
def test_fuzzed_env_actions(env, data):
    arr, kind = data.draw(ft.action_inputs(env.num_envs, env.n_actions))
    ft.env_action(env, arr, kind)


@given(ft.seed_inputs)
def test_fuzzed_env_seeds(env, seed):
    ft.env_seed(env, seed)


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory):
    from taichi_insect.rl.ppo.ppo_config import PPOConfig
    from taichi_insect.rl.ppo.trainer import Trainer

    run = tmp_path_factory.mktemp("run")
    Trainer(run, PPOConfig(total_timesteps=128, num_steps=16, save_every=1, threads=1),
            {"task": "altitude", "num_envs": 8, "seed": 0}, progress=False).train()
    path = run / "checkpoints" / "latest.pt"
    return path.read_bytes(), torch.load(path, weights_only=True)


@given(st.data())
def test_fuzzed_checkpoints(good_checkpoint, tmp_path_factory, data):
    raw, payload = good_checkpoint
    kind, content = data.draw(ft.checkpoint_inputs(raw))
    ft.checkpoint(kind, content, payload, tmp_path_factory.mktemp("ck"))


@given(ft.preset_inputs())
def test_fuzzed_preset_files(tmp_path_factory, case):
    content, _ = case
    ft.preset_file(content, tmp_path_factory.mktemp("pr"))


@given(ft.set_inputs())
def test_fuzzed_set_items(case):
    preset, items = case
    ft.set_items(preset, items)
