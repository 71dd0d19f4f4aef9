"""Env settings as stored: every shipped checkpoint's and preset's env settings (each stage's, and
`--set env.KEY=...`) migrate into today's EnvConfig sections through the one migration
(`upgrade_env_settings`), flat keys and section tables alike; the old flat switches mean what
they meant."""

from pathlib import Path

import pytest

from taichi_insect.rl.env.config import EnvConfig, upgrade_env_settings
from taichi_insect.rl.env.config_migration import FLAT_KEYS, FLAT_SWITCHES
from taichi_insect.rl.env.observations import DEFAULT_STATE, PAPER_STATE, TERMS

DATA = Path(__file__).resolve().parents[1] / "taichi_insect" / "data"
CHECKPOINTS = sorted((DATA / "policies").glob("*.pt"))
PRESETS = sorted((DATA / "presets").glob("*.toml"))


def old_state_size(flat: dict) -> int:
    """The state's width by the rule of the flat settings (the env's docstring before its terms):
    12 with paper_state, else 19 (+ 2 offsets with an extended or symmetric action set), + 4 with
    observe_phase, + 1 with observe_time, + 3 with observe_target_velocity."""
    extended = flat.get("action_set", "paper") in ("extended", "symmetric")
    size = 12 if flat.get("paper_state") else 19 + 2 * extended
    return size + 4 * bool(flat.get("observe_phase")) + bool(flat.get("observe_time")) \
        + 3 * bool(flat.get("observe_target_velocity"))


def test_there_are_shipped_files_to_check():
    assert len(CHECKPOINTS) >= 4 and len(PRESETS) >= 5


@pytest.mark.parametrize("path", CHECKPOINTS, ids=lambda p: p.name)
def test_every_shipped_checkpoints_env_settings_migrate_and_build_its_env(path, f32):
    from taichi_insect.rl import make
    from taichi_insect.rl.ppo import checkpoint

    data = checkpoint.load(path)
    flat = {k: tuple(v) if isinstance(v, list) else v for k, v in data["env"].items()}
    migrated = upgrade_env_settings(flat)
    assert not set(migrated) & (set(FLAT_KEYS) | set(FLAT_SWITCHES))
    config = EnvConfig().replace(**migrated)
    assert config == EnvConfig().replace(**flat)
    if set(flat) & set(EnvConfig.SECTIONS):  # written with today's sections: nothing else to migrate
        old_keys = set(flat) & (set(FLAT_KEYS) | set(FLAT_SWITCHES))  # a preset's flat key beside them
        assert {k: v for k, v in migrated.items() if k not in EnvConfig.SECTIONS} == \
            {k: v for k, v in flat.items() if k not in EnvConfig.SECTIONS and k not in old_keys}
        if not old_keys:
            assert migrated == flat
        env = make(**{**flat, "num_envs": 1})
        width = sum(TERMS[n].size(env) for n in env.observation_terms if not TERMS[n].image)
        assert set(config.observation.state) <= set(env.observation_terms)  # and the task's own
        assert env.single_observation_space["state"].shape == (width,)
        assert env.single_action_space.shape == (len(env.action_term.components),)
        return
    assert config.action.term == flat.get("action_set", "paper")
    assert config.simulation.control_wingbeats == {**EnvConfig().simulation.control_wingbeats,
                                                   **flat.get("control_wingbeats", {})} or \
        config.simulation.control_wingbeats == flat["control_wingbeats"]
    env = make(**{**flat, "num_envs": 1})
    assert env.single_observation_space["state"].shape == (old_state_size(flat),)
    assert env.single_action_space.shape == (6 if flat.get("action_set") in ("extended", "symmetric") else 4,)
    assert ("depth" in env.single_observation_space.spaces) == (flat["task"] == "avoid")
    assert env.observes_time == bool(flat.get("observe_time"))
    assert ("arrival" in env.termination_terms) == bool(flat.get("end_at_target"))


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.name)
def test_every_shipped_presets_stage_env_settings_migrate(path):
    from taichi_insect.rl.recipes import presets

    _, stages = presets.load(path)
    for stage in stages:
        flat = {k: tuple(v) if isinstance(v, list) else v for k, v in stage.env.items()}
        config = EnvConfig().replace(**upgrade_env_settings(flat))
        assert config == EnvConfig().replace(**flat)
        assert EnvConfig().replace(**config.to_dict()) == config  # today's tables read back
        want = set(PAPER_STATE if flat.get("paper_state") else DEFAULT_STATE)
        want |= {n for k, n in (("observe_phase", "phase"), ("observe_time", "time_left"),
                                ("observe_target_velocity", "target_velocity"),
                                ("observe_airspeed", "airspeed")) if flat.get(k)}
        if "state" in flat.get("observation", {}):  # a section table names the terms itself
            want = set(flat["observation"]["state"])
        assert set(config.observation.state) == want
        assert ("arrival" in config.termination.terms) == bool(flat.get("end_at_target"))
        for key, (section, name) in FLAT_KEYS.items():
            if key in flat:
                assert getattr(getattr(config, section), name) == flat[key], key


def test_old_flat_keys_and_new_tables_given_with_set_reach_the_sections():
    from taichi_insect.rl.recipes import presets

    _, stages = presets.load("hoverfly-goal", [
        "env.observe_time=true", 'env.action_set="symmetric"', "env.control_wingbeats.hoverfly=2.0",
        "env.sensors.image_size=16", "env.termination.episode_seconds.morpho=3.0"])
    for stage in stages:
        config = EnvConfig().replace(**stage.env)
        assert "time_left" in config.observation.state and config.action.term == "symmetric"
        assert config.simulation.control_wingbeats["hoverfly"] == 2.0
        assert config.simulation.control_wingbeats["morpho"] == 1.0  # a --set into a table merges
        assert config.sensors.image_size == 16 and config.termination.episode_seconds["morpho"] == 3.0
        assert config.termination.episode_seconds["hoverfly"] == 2.0
    # a section's table given later wins over the file's flat key (hoverfly-goal: action_set extended)
    _, stages = presets.load("hoverfly-goal", ["env.action.term=paper", 'env.observation.state=["target"]'])
    config = EnvConfig().replace(**stages[0].env)
    assert config.action.term == "paper" and config.observation.state == ("target",)


def test_the_flat_switches_add_and_remove_their_terms_over_what_is_there():
    c = EnvConfig().replace(task="goal", paper_state=True, observe_time=True, end_at_target=True)
    assert c.observation.state == (*PAPER_STATE, "time_left") or set(c.observation.state) == \
        {*PAPER_STATE, "time_left"}
    assert "arrival" in c.termination.terms
    c = c.replace(paper_state=False, observe_time=False, end_at_target=False, observe_phase=True)
    assert set(c.observation.state) == {*DEFAULT_STATE, "phase"} and "arrival" not in c.termination.terms
    c = EnvConfig().replace(observation={"state": ["target", "velocity"]}, observe_phase=True)
    assert set(c.observation.state) == {"target", "velocity", "phase"}
    with pytest.raises(ValueError, match="observe_phase must be true or false"):
        EnvConfig().replace(observe_phase="yes")
    with pytest.raises(ValueError, match="observation term 'wind' unknown"):
        EnvConfig().replace(observation={"state": ["target", "wind"]})
    with pytest.raises(ValueError, match="unknown ObservationConfig setting 'bogus'"):
        EnvConfig().replace(observation={"bogus": 1})


def test_version_1_reward_options_still_migrate():
    env = upgrade_env_settings({"reward_weights": [1.0, 0.1, 0.0, 0.0, 1.0], "observe_phase": True},
                               {"alive_bonus": 1.0, "reward_clip": 5.0})
    assert env["rewards"] == {"goal": 1.0, "kinematic": 0.1, "dynamics": 0.0, "balance": 0.0,
                              "collision": 1.0, "alive": 1.0}
    assert env["reward_settings"] == {"clip": 5.0} and "phase" in env["observation"]["state"]


def test_a_stage_recorded_with_the_flat_settings_resumes_without_a_change():
    """A preset stage's record written before the sections (its env the flat EnvConfig's whole
    table) compares equal with the stage's settings now (curriculum.settings_changes)."""
    from taichi_insect.rl.recipes import curriculum, presets

    _, stages = presets.load("morpho-avoid")
    for stage in stages:
        now = curriculum.stage_settings(stage)
        config = EnvConfig().replace(**stage.env)
        flat = {k: v for k, v in now["env"].items() if k not in EnvConfig.SECTIONS}
        for key, (section, name) in FLAT_KEYS.items():
            value = getattr(getattr(config, section), name)
            flat[key] = list(value) if isinstance(value, tuple) else value
        for key, (section, name, terms, inverted) in FLAT_SWITCHES.items():
            flat[key] = all(t in getattr(getattr(config, section), name) for t in terms) != inverted
        old = {**now, "env": dict(sorted(flat.items()))}
        assert curriculum._plain(curriculum._env_resolved(old)) == now
