"""The shipped policies load and fly to their goals (a regression check on few episodes; the
targets are measured with `eval` over 256 episodes, see data/policies/README.md)."""

import functools
import importlib.resources
from pathlib import Path

import pytest


def policy(name) -> Path:
    return Path(str(importlib.resources.files("taichi_insect") / "data" / "policies" / name))


@functools.cache
def evaluated(name) -> dict:
    """`evaluate` of a shipped policy over 16 episodes (seed 7), flown once for all the tests
    of this module that read it (each test calls it under the module's float32 backend)."""
    from taichi_insect.rl.eval.evaluate import evaluate

    return evaluate(policy(name), episodes=16, seed=7)


# measured (policies README): hoverfly (v3, 16 substeps) 0.99 and 1.00 success over 128 episodes
# on seeds 2525 and 3636, 106.2 deg, 188.0 Hz (v2: 1.00 on 4242 and 31337, 100.2 deg, 186.2 Hz)
# Morpho (v2) 1.00 success on both seeds, 129.2 deg, 8.50 Hz: on physics v2 its trim needs 8.25 Hz
# (`trim morpho`), above the measured 6.5 +/- 0.9 Hz, and the policy flies at its range's top
# (8.5 Hz); the hoverfly flies at its measured 186 Hz
@pytest.mark.parametrize("name, species, min_success, amplitude_deg, frequency_hz, frequency_tol_hz", [
    ("hoverfly_goal_extended.pt", "hoverfly", 0.8, 100.0, 186.0, 15.0),
    ("morpho_goal_extended.pt", "morpho", 0.8, 130.0, 8.25, 0.5),
])
def test_shipped_goal_policy_reaches_goals_with_measured_kinematics(
        name, species, min_success, amplitude_deg, frequency_hz, frequency_tol_hz, f32):
    res = evaluated(name)
    assert res["collision_rate"] <= 0.1
    assert res["success_rate"] >= min_success
    kin = res["kinematics"][species]
    assert kin["amplitude_mean_deg"] == pytest.approx(amplitude_deg, abs=20)
    assert kin["frequency_mean_hz"] == pytest.approx(frequency_hz, abs=frequency_tol_hz)


@pytest.mark.parametrize("name, species", [("hoverfly_goal_extended.pt", "hoverfly"),
                                           ("hoverfly_avoid_extended.pt", "hoverfly"),
                                           ("morpho_goal_extended.pt", "morpho"),
                                           ("morpho_avoid_extended.pt", "morpho")])
def test_shipped_policies_fly_without_spinning(name, species, f32):
    """Net heading turn rate per episode; measured 50 deg/s (hoverfly goal on v3, the preset from
    scratch, 128 episodes; 41-44 on v2; without the fine stage's hold_turn it gave 113 deg/s),
    19-21 deg/s (hoverfly avoid from its preset, 128), 49 deg/s (Morpho goal, 256) and 24 deg/s (Morpho avoid,
    128). The Morpho goal policy shipped before the mid-beat latches turned 261 deg/s."""
    motion = evaluated(name)["body_motion"][species]
    assert motion["heading_turn_rate_mean_deg_s"] < 150.0, (name, motion)


@pytest.mark.parametrize("name", ["drosophila_track.pt", "drosophila_track_residual.pt"])
def test_shipped_track_policies_follow_held_out_real_flights(name, f32):
    """The fruit fly on the first 4 held-out flight segments, each from its beginning (`eval`'s
    order); measured on all 26 (policies README, seed 2468): 86.8 % (direct) and 93.4 % (residual,
    half-wingbeat decisions) of the reference time flown, median error 0.20 and 0.06 body lengths."""
    from taichi_insect.analysis import fidelity
    from taichi_insect.rl.eval.evaluate import evaluate

    if not fidelity.DATASETS["flydra"].exists():
        pytest.skip("the flydra tracks live in ../shared beside the checkout")
    res = evaluate(policy(name), episodes=4, seed=7, trajectory="flydra:test")
    tr = res["tracking"]
    assert res["task"] == "track" and tr["episodes_scored"] == 4
    assert tr["reference_time_flown_fraction"] >= 0.5 and tr["error_body_lengths"]["median"] <= 1.0, tr


def test_shipped_hoverfly_avoid_policy_crosses_the_pillars(f32):
    """Stage 1 with depth vision on physics v2 (15 s limit); trained from scratch by `train --preset
    hoverfly-avoid`; measured over 128 episodes (policies README): 92.2 % success, 7.8 % collisions
    (seed 4242), 91.4 % / 8.6 % (seed 31337), 90.4 % / 9.6 % pooled over four eval seeds."""
    res = evaluated("hoverfly_avoid_extended.pt")
    assert res["task"] == "avoid"
    assert res["success_rate"] >= 0.6 and res["collision_rate"] <= 0.3, res
    assert res["kinematics"]["hoverfly"]["frequency_mean_hz"] == pytest.approx(186.0, abs=15)


def test_shipped_morpho_avoid_policy_crosses_the_pillars_to_its_target_point(f32):
    """Stage 1 with depth vision on physics v2 (30 s limit, the arrival ends the episode);
    trained from scratch by `train --preset morpho-avoid`; measured over 128 episodes (policies
    README): 95.3 % success, 4.7 % collisions (seed 4242), 90.6 % / 9.4 % (seed 31337), 91.4 % /
    8.6 % (seed 5151), closest approach 8.3 cm (median) against the 9 cm reach radius, 8.50 Hz
    (its range's top; the v2 Morpho cannot hover). The policy it replaced (stages 3-6 from the
    goal policy) collided in 3.1 % / 1.6 %; the v1 policy, warm-started on v2, in 94-96 %."""
    res = evaluated("morpho_avoid_extended.pt")
    assert res["task"] == "avoid" and res["collision_rate"] <= 0.2, res
    assert res["success_rate"] >= 0.75, res
    assert res["closest_approach_m"]["median"] < 2 * 0.045, res["closest_approach_m"]  # two body lengths
    assert res["kinematics"]["morpho"]["frequency_mean_hz"] == pytest.approx(8.5, abs=0.5)


def test_shipped_hoverfly_clutter_policy_crosses_the_pillars_in_the_disturbed_world(f32):
    """`hoverfly_avoid.pt`, the `hoverfly-clutter` preset's pillars policy, in the world it was
    trained in (default turbulence, randomised body, delay, noisy senses; 20 s limit); measured
    over 128 episodes of eval seed 6007 (policies README): 78.9 % success, 16.4 % collisions."""
    res = evaluated("hoverfly_avoid.pt")
    assert res["task"] == "avoid" and res["success_rate"] >= 0.5 and res["collision_rate"] <= 0.4, res


# sha256 of the species files the v1 policies were trained with, as they stood at commit
# 43e503d, now frozen in data/species/legacy/v1 (the earlier shipped policies, in the git history)
V1_SPECIES_SHA256 = {
    "hoverfly": "258ff91091c6baa96e6076ec7b052f4368d7dec0d09ed22b7259804efe0435c8",
    "morpho": "9fc02cc85fd1d202fcc224a2bf34c71e12bc8cbcfd1ace0ea8dafee8e4951e19",
    "bumblebee": "fd11a6e1b39b53f6058e916eb9787032105d8390e17fa06e182801ca43cc76ad",
}


@pytest.mark.parametrize("name", ["hoverfly_goal_extended.pt", "hoverfly_avoid_extended.pt",
                                  "morpho_goal_extended.pt", "morpho_avoid_extended.pt",
                                  "hoverfly_recover.pt", "drosophila_recover.pt", "drosophila_track.pt",
                                  "drosophila_track_residual.pt", "hoverfly_avoid.pt"])
def test_shipped_policies_fly_the_physics_they_were_trained_on(name, f32):
    """Every shipped policy was trained on one of main's current physics versions (v2, the
    default, with its frozen species files; or v3, the hoverfly goal policy since 2026-12-25),
    never the legacy v1, and records the sha256 of every species file it flew: they must be
    today's files, or the policy was trained on other physics and must be retrained."""
    import hashlib

    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.ppo.policy import load_env

    env, data = load_env(policy(name), num_envs=2)
    assert data["env"]["physics"] == env.config.physics in ("v2", "v3") and env.sim.dynamics == "coupled"
    assert EnvConfig.physics == "v2"  # the default; a policy of another version names its own
    today = {sp.name: hashlib.sha256(Path(sp.path).read_bytes()).hexdigest() for sp in env.sim.species}
    assert data["species_sha256"] == today, f"{name} was trained on other species files: retrain it"


def test_v1_species_files_are_frozen(f32):
    """Checkpoints without a physics version load as v1 and fly the rigid-body step with the
    frozen v1 species files, whose contents must stay those the v1 policies learned on."""
    import hashlib

    from taichi_insect.rl.env.config import EnvConfig
    from taichi_insect.rl.env.vector_env import InsectVectorEnv

    env = InsectVectorEnv(EnvConfig(species=tuple(V1_SPECIES_SHA256), num_envs=3, physics="v1"))
    assert env.sim.dynamics == "rigid"
    for sp in env.sim.species:
        assert Path(sp.path).parent.name == "v1"
        assert hashlib.sha256(Path(sp.path).read_bytes()).hexdigest() == V1_SPECIES_SHA256[sp.name]
