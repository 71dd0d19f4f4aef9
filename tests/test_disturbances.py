"""The disturbed world in the env: the wind field sampled into the simulator, pushes sized by their
open-loop effect, the recovery rule, the attitude terms, determinism and snapshots."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from taichi_insect.physics.frames import quat_from_euler
from taichi_insect.physics.species import species_for_physics
from taichi_insect.rl.env import push_calibration as pc
from taichi_insect.rl.env import pushes
from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.vector_env import InsectVectorEnv

PUSHES = {"roll": 100.0, "pitch": 40.0, "yaw": 90.0}


def recover_config(n=6, wind=None, **kw):
    cfg = EnvConfig(task="recover", num_envs=n, species=("hoverfly",)).replace(
        simulation={"control_wingbeats": {"hoverfly": 1.0}, "wind": wind},
        events={"push_peak_deg": dict(PUSHES)},
        rewards={"goal": 1.0, "attitude": 1.0, "alive": 1.0},
        termination={"episode_seconds": {"hoverfly": 0.4}})
    return cfg.replace(**kw) if kw else cfg


def trim_actions(env):
    return env.trim_action.expand(env.num_envs, -1).clone() if env.trim_action.ndim == 1 else env.trim_action


def test_a_calibrated_push_peaks_at_the_stated_angle_with_the_wingbeat_held(f32):
    """The torque torque_for_peak gives, applied for one wingbeat to a fresh insect at the hover
    trim, drives the open-loop attitude error (against an unpushed twin) to the stated peak within
    the window, to a few percent (log-log interpolation between the grid's torques)."""
    path = str(species_for_physics("hoverfly", "v2"))
    cal = pc.calibrate(path)
    assert (np.diff(cal.peak_deg, axis=1) >= 0).all() and cal.peak_deg[:, -1].min() > 170
    targets = {"roll": 100.0, "pitch": 40.0, "yaw": 90.0}
    torques = {a: float(cal.torque_for_peak(a, p)) for a, p in targets.items()}
    # an independent run of just those three pushes and a twin
    from taichi_insect.physics import trim
    from taichi_insect.physics.simulator import Simulator
    from taichi_insect.rl.env.trim_commands import trim_command

    sim = Simulator([path], np.zeros(4, int), control_wingbeats=1.0)
    freq, offset, pitch, _ = trim_command(path, "full", "fourier", "v2")
    sim.reset(pitch=np.full(4, pitch), frequency=np.full((4, 2), freq))
    trim.set_stroke_offset(sim, np.full(4, offset))
    peak = dict.fromkeys(targets, 0.0)
    for step in range(int(math.ceil(cal.window_wingbeats.max()))):
        q = sim.quaternion.double().numpy()
        torque = np.zeros((4, 3))
        if step == 0:
            for j, a in enumerate(targets):
                torque[j] = pc.torque_axis_body(a, q[j:j + 1])[0] * torques[a]
        sim.external[:, 3:] = torch.as_tensor(torque, dtype=sim.dtype)
        sim.advance()
        q = sim.quaternion.double().numpy()
        for j, a in enumerate(targets):
            if step < cal.window_wingbeats[pc.AXES.index(a)]:
                err = math.degrees(pc.attitude_error_rad(a, q[j:j + 1], q[3:4])[0])
                peak[a] = max(peak[a], err)
    for a, want in targets.items():
        assert abs(peak[a] - want) < 0.05 * want, (a, peak[a], want)
    with pytest.raises(ValueError, match=r"push peak roll must lie in \["):
        cal.torque_for_peak("roll", 179.9)


def test_the_push_event_applies_one_wingbeat_of_torque_at_its_drawn_step_and_is_seeded(f32):
    env = InsectVectorEnv(recover_config())
    env.reset(seed=3, options={"randomize_clocks": False})
    start, axis = env.push_start.clone(), env.push_axis.clone()
    period = float(env.period[0])
    assert (axis >= 0).all() and ((start * period >= 0.1 - period) & (start * period <= 0.2 + period)).all()
    seen = []
    for _ in range(int(start.max()) + 3):
        env.step(trim_actions(env))
        seen.append(env.sim.external[:, 3:].double().norm(dim=-1).clone())
    seen = torch.stack(seen)  # (steps, N): the torque applied at each step
    for i in range(env.num_envs):
        on = torch.nonzero(seen[:, i] > 0).flatten().tolist()
        assert on == [int(start[i])], (i, on, int(start[i]))  # one control interval = one wingbeat
    again = InsectVectorEnv(recover_config())
    again.reset(seed=3, options={"randomize_clocks": False})
    assert torch.equal(again.push_start, start) and torch.equal(again.push_axis, axis)
    assert torch.equal(again.push_torque, env.push_torque)
    other = InsectVectorEnv(recover_config())
    other.reset(seed=4, options={"randomize_clocks": False})
    assert not torch.equal(other.push_torque, env.push_torque)


def test_without_pushes_the_env_pushes_nothing_and_reports_no_push(f32):
    env = InsectVectorEnv(recover_config(events={"push_peak_deg": {}}))
    env.reset(seed=1)
    for _ in range(3):
        *_, info = env.step(trim_actions(env))
        assert "push" not in info and float(env.sim.external.abs().max()) == 0.0


def fake_env(steps, start, last_out, period=0.005, trim_hz=200.0, axis=0):
    n = len(steps)
    t = lambda x: torch.as_tensor(x, dtype=torch.int64)  # noqa: E731
    return SimpleNamespace(
        steps=t(steps), push_start=t(start), push_last_out=t(last_out), push_axis=t([axis] * n),
        push_peak_target_deg=torch.full((n,), 50.0, dtype=torch.float64),
        push_peak_deg=torch.zeros(n, dtype=torch.float64),
        period=torch.full((n,), period, dtype=torch.float64), device="cpu", species_index=np.zeros(n, int),
        pushes=SimpleNamespace(trim_hz=torch.full((n,), trim_hz, dtype=torch.float64), pulse=[(1, 1.0)]))


def test_the_recovery_rule_counts_from_the_pulse_to_the_last_step_out_and_needs_a_hold():
    # roll: the real fly's 30 ms = 6.03 wingbeats at 201 Hz; at 200 Hz and 5 ms steps the hold is 7 steps
    hold = math.ceil(pc.real_recovery_wingbeats("roll") / 200.0 / 0.005)
    env = fake_env(steps=[40, 40, 40, 12, 40], start=[5, 5, 5, 5, 5],
                   last_out=[10, 40 - hold, 40 - hold - 1, -1, -1])
    rec = pushes.record(env, failed=torch.tensor([False, False, False, False, True]))
    assert rec["pushed"].tolist() == [True] * 5
    assert rec["recovered"].tolist() == [True, False, True, True, False]
    assert rec["recovery_s"][0] == pytest.approx((11 - 5) * 0.005)
    assert rec["recovery_wingbeats"][0] == pytest.approx((11 - 5) * 0.005 * 200.0)
    assert rec["recovery_s"][3] == 0.0  # never out of the bound
    assert math.isnan(rec["recovery_s"][1]) and math.isnan(rec["recovery_s"][4])
    early = pushes.record(fake_env(steps=[5], start=[5], last_out=[-1]), failed=torch.tensor([False]))
    assert early["pushed"].tolist() == [False] and early["recovered"].tolist() == [False]


def test_the_attitude_error_observation_is_the_rotation_vector_from_the_reference(f32):
    env = InsectVectorEnv(recover_config(n=3, observation={"state": ["attitude_error"]}))
    env.reset(seed=0)
    ref = quat_from_euler(np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.4, 0.2]), np.array([0.0, 1.0, -0.5]))
    env.attitude_ref[:] = torch.as_tensor(ref)
    axis = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.6, 0.0, 0.8]])
    angle = np.array([0.3, 2.0, 1.1])
    half = 0.5 * angle[:, None]
    rel = np.concatenate([np.cos(half), np.sin(half) * axis], 1)  # body-frame rotation from ref
    w1, v1, w2, v2 = ref[:, :1], ref[:, 1:], rel[:, :1], rel[:, 1:]
    q = np.concatenate([w1 * w2 - (v1 * v2).sum(1, keepdims=True), w1 * v2 + w2 * v1 + np.cross(v1, v2)], 1)
    env.sim.state[:, 3:7] = torch.as_tensor(q, dtype=env.sim.dtype)
    got = pushes.rotation_vector_body(env).numpy()
    assert np.allclose(got, axis * angle[:, None], atol=1e-5)
    assert np.allclose(pushes.rotation_error_rad(env).numpy(), angle, atol=1e-5)
    # the within_bound reward's ratio: the yaw push's heading over 2 deg, the others' angle over 10
    env.push_axis[:] = torch.tensor([pc.AXES.index("yaw"), pc.AXES.index("roll"), -1])
    heading = pushes.attitude_error_rad(env).numpy()
    from taichi_insect.physics.frames import euler_from_quat

    d = euler_from_quat(q)[0, 2] - euler_from_quat(ref)[0, 2]
    assert np.isclose(heading[0], abs((d + np.pi) % (2 * np.pi) - np.pi), atol=1e-5)
    expected = np.array([heading[0] / np.radians(2.0), angle[1] / np.radians(10.0),
                         angle[2] / np.radians(10.0)])
    assert np.allclose(pushes.bound_ratio(env).numpy(), expected, rtol=1e-4)


def test_the_world_wind_reaches_the_simulator_and_is_seeded_per_episode(f32):
    wind = {"kind": "uniform", "velocity_m_s": [0.4, -0.1, 0.0]}
    uniform = InsectVectorEnv(recover_config(wind=wind))
    uniform.reset(seed=0)
    uniform.step(trim_actions(uniform))
    assert np.allclose(uniform.sim.wind.double().numpy(), [0.4, -0.1, 0.0], atol=1e-7)
    assert float(uniform.sim.air[:, 3:].abs().max()) == 0.0
    still = InsectVectorEnv(recover_config())
    still.reset(seed=0)
    still.step(trim_actions(still))
    assert float(still.sim.air.abs().max()) == 0.0
    turb = [InsectVectorEnv(recover_config(wind={"kind": "turbulence"})) for _ in range(2)]
    for e in turb:
        e.reset(seed=7)
        for _ in range(2):
            e.step(trim_actions(e))
    assert torch.equal(turb[0].sim.air, turb[1].sim.air)
    air = turb[0].sim.air.double()
    # sheared and changing
    assert float(air[:, 3:12].abs().max()) > 0.1 and float(air[:, 12:].abs().max()) > 0.01
    before = {k: v.clone() for k, v in turb[0].wind.state_dict().items()}
    mask = torch.zeros(turb[0].num_envs, dtype=torch.bool)
    mask[2] = True
    turb[0].reset(options={"reset_mask": mask})
    after = turb[0].wind.state_dict()
    changed = [k for k in before if not torch.equal(before[k][2], after[k][2])]
    assert changed and all(torch.equal(before[k][[0, 1, 3]], after[k][[0, 1, 3]]) for k in before)


def test_a_snapshot_restores_the_push_and_the_wind_exactly(f32):
    cfg = recover_config(wind={"kind": "turbulence"})
    env = InsectVectorEnv(cfg)
    env.reset(seed=11)
    for _ in range(5):
        env.step(trim_actions(env))
    state = env.get_state()
    runs = []
    for _ in range(2):
        env.set_state(state)
        out = []
        for _ in range(30):
            obs, r, te, tr, info = env.step(trim_actions(env))
            out.append((obs["state"].clone(), r.clone(), env.push_peak_deg.clone()))
        runs.append(out)
    for a, b in zip(*runs):
        assert all(torch.equal(x, y) for x, y in zip(a, b))
    fresh = InsectVectorEnv(cfg)
    fresh.reset(seed=99)
    fresh.set_state(state)
    assert torch.equal(fresh.push_torque, state["env.push_torque"])
    assert all(torch.equal(v, state["world.wind"][k]) for k, v in fresh.wind.state_dict().items())


@pytest.mark.parametrize("events, match", [
    ({"push_peak_deg": {"spin": 10.0}}, "names axis 'spin'"),
    ({"push_peak_deg": {"roll": 200.0}}, r"push_peak_deg\['roll'\] must lie in \(0, 170\]"),
    ({"push_start_s": [0.3, 0.1]}, "push_start_s must be"),
])
def test_bad_push_settings_are_refused(events, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(task="recover").replace(events=events)


def test_a_bad_wind_table_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="length_scale_m"):
        EnvConfig().replace(simulation={"wind": {"kind": "turbulence", "length_scale_m": -1.0}})


def test_the_delay_acts_each_action_a_drawn_number_of_control_steps_late(f32):
    from taichi_insect.physics.kinematics import AMP_CMD

    cfg = recover_config(n=4, events={"push_peak_deg": {}}, action={"delay_ms": [5.0, 5.0]})
    env = InsectVectorEnv(cfg)
    env.reset(seed=2)
    period_ms = 1e3 * float(env.period[0])  # one hoverfly wingbeat, about 5 ms: the delay is one step
    assert env.delay_steps.tolist() == [round(5.0 / period_ms)] * 4 == [1] * 4
    g = torch.Generator().manual_seed(0)
    sent = []
    for _ in range(4):
        a = (torch.rand(4, env.n_actions, generator=g) * 2 - 1).float()
        sent.append(env.commands(a.double())["amplitude"])
        env.step(a)
        latched = env.sim.wingbeat[..., AMP_CMD].double()
        want = env.commands(env.trim_action.double())["amplitude"] if len(sent) == 1 else sent[-2]
        assert torch.allclose(latched, want), len(sent)
    none = InsectVectorEnv(recover_config(n=4, events={"push_peak_deg": {}}))
    assert none.max_delay_steps == 0


def test_state_noise_has_the_configured_spread_on_its_terms_only_and_is_seeded(f32):
    names = ["target", "velocity", "angular_velocity"]
    base = dict(n=64, events={"push_peak_deg": {}}, observation={"state": names})
    clean, noisy, again = (InsectVectorEnv(recover_config(**base, sensors=s)) for s in
                           ({}, {"state_noise": {"velocity": 0.05}}, {"state_noise": {"velocity": 0.05}}))
    diffs = []
    for e in (clean, noisy, again):
        e.reset(seed=4)
    for _ in range(5):
        outs = [e.step(trim_actions(e))[0]["state"].double().clone() for e in (clean, noisy, again)]
        assert torch.equal(outs[1], outs[2])
        diffs.append(outs[1] - outs[0])
    d = torch.stack(diffs)  # target (3), velocity (3), angular velocity (3)
    assert float(d[..., :3].abs().max()) == 0.0 and float(d[..., 6:].abs().max()) == 0.0
    sd = float(d[..., 3:6].std())
    assert abs(sd - 0.05) < 0.1 * 0.05, sd  # 960 draws: the sample SD within 10 %


def test_the_randomise_event_varies_each_episodes_body_within_its_range(f32):
    cfg = recover_config(n=16, events={"push_peak_deg": {}, "randomise": {"mass": 0.2, "wing": 0.1}})
    env = InsectVectorEnv(cfg)
    env.reset(seed=8)
    v = env.sim.body_variation
    assert (v[:, 0] - 1).abs().max() <= 0.2 and (v[:, 2] - 1).abs().max() <= 0.1
    assert float(v[:, 0].std()) > 0.05 and torch.equal(v[:, 1], torch.ones(16, dtype=v.dtype))
    w = env.sim.weights()
    assert torch.allclose(w / w.mean() * v[:, 0].mean(), v[:, 0].double(), rtol=1e-12)
    twin = InsectVectorEnv(cfg)
    twin.reset(seed=8)
    assert torch.equal(twin.sim.body_variation, v)
    state = env.get_state()
    other = InsectVectorEnv(cfg)
    other.reset(seed=9)
    other.set_state(state)
    assert torch.equal(other.sim.body_variation, v)
    with pytest.raises(ValueError, match=r"randomise\['size'\]"):
        EnvConfig().replace(events={"randomise": {"size": 0.1}})


def test_a_scene_names_its_wind_and_a_bad_one_is_refused_naming_the_file(tmp_path, f32):
    from taichi_insect.errors import DataFileError
    from taichi_insect.scenes.scene import load_scene

    body = ('[scene]\nname = "breezy"\n[bounds]\nmin_m = [-2.0, -2.0, 0.0]\nmax_m = [2.0, 2.0, 2.0]\n'
            '[ground]\nheight_m = 0.0\n[[spawn]]\nmin_m = [-0.1, -0.1, 0.9]\nmax_m = [0.1, 0.1, 1.1]\n')
    good = tmp_path / "breezy.toml"
    good.write_text(body + '[wind]\nkind = "uniform"\nvelocity_m_s = [0.0, 0.3, 0.0]\n')
    assert load_scene(good).wind == {"kind": "uniform", "velocity_m_s": [0.0, 0.3, 0.0]}
    env = InsectVectorEnv(recover_config(n=2, scene=str(good)))
    env.reset(seed=0)
    env.step(trim_actions(env))
    assert np.allclose(env.sim.wind.double().numpy(), [0.0, 0.3, 0.0], atol=1e-7)
    override = InsectVectorEnv(recover_config(n=2, scene=str(good), wind={"kind": "still"}))
    override.reset(seed=0)
    override.step(trim_actions(override))
    assert float(override.sim.air.abs().max()) == 0.0  # the env's own table wins
    bad = tmp_path / "bad.toml"
    bad.write_text(body + '[wind]\nkind = "turbulence"\nintensity = -0.3\n')
    with pytest.raises(DataFileError, match=r"bad\.toml.*wind.*intensity"):
        load_scene(bad)


def test_an_eval_override_of_a_section_merges_into_the_checkpoints_section(f32, monkeypatch):
    """`eval --env simulation='{"wind": ...}'` flies the policy in wind at its own control interval:
    a section given as a table merges into the checkpoint's section, as EnvConfig.replace merges
    one; it does not reset the section's other settings to their defaults."""
    from taichi_insect.rl.ppo import policy

    saved = {"task": "recover", "species": ["hoverfly"], "num_envs": 2, "physics": "v2",
             "simulation": {"control_wingbeats": {"hoverfly": 1.0}, "latches_per_wingbeat": {"hoverfly": 2}},
             "rewards": {"goal": 1.0, "attitude": 1.0}}
    monkeypatch.setattr(policy.ckpt, "load", lambda path: {"env": saved})
    monkeypatch.setattr(policy.ckpt, "check_species", lambda *a, **k: None)
    monkeypatch.setattr(policy.ckpt, "resolve", lambda path: path)
    wind = {"kind": "uniform", "velocity_m_s": [0.2, 0.0, 0.0]}
    env, _ = policy.load_env("x.pt", None, simulation={"wind": wind}, rewards={"alive": 1.0})
    assert env.config.simulation.wind == wind
    assert env.config.simulation.control_wingbeats == {"hoverfly": 1.0}
    assert env.config.simulation.latches_per_wingbeat == {"hoverfly": 2}
    assert env.config.rewards == {"alive": 1.0}  # the reward table is not a section: replaced whole


def spawned_velocity(wind, speed_m_s, steps=0):
    """(N, 3) world m/s: the hoverflies' velocity after a goal env's reset (and `steps` trim steps)
    in the wind table `wind`, spawned in level flight at speed_m_s (0: at rest)."""
    events = {"spawn_speed_m_s": {"hoverfly": speed_m_s}} if speed_m_s else {}
    cfg = EnvConfig(task="goal", num_envs=4, species=("hoverfly",)).replace(
        simulation={"wind": wind}, events=events)
    env = InsectVectorEnv(cfg)
    env.reset(seed=3)
    for _ in range(steps):
        env.step(trim_actions(env))
    return env.sim.velocity.double().numpy()


def test_an_insect_spawned_in_level_flight_flies_its_trim_speed_through_the_air(f32):
    """spawn_speed_m_s is an airspeed (the trim it spawns at is the trim through the air): in a
    uniform wind W an insect spawned in level flight moves over the ground at W plus what it has in
    still air, at the reset and after a control step (Galilean invariance, to float32 rounding);
    one spawned at rest stays at rest over the ground."""
    wind_m_s = np.array([0.3, -0.2, 0.05])
    uniform = {"kind": "uniform", "velocity_m_s": wind_m_s.tolist()}
    for steps in (0, 1):
        still = spawned_velocity(None, 0.5, steps)
        windy = spawned_velocity(uniform, 0.5, steps)
        assert np.abs(np.linalg.norm(still[:, :2], axis=1) - 0.5).max() < (1e-6 if steps == 0 else 0.2)
        assert np.abs(windy - wind_m_s - still).max() < 1e-4
    assert np.abs(spawned_velocity(uniform, 0.0)).max() == 0.0


def test_the_airspeed_term_is_the_velocity_through_the_air_in_body_axes(f32):
    """`airspeed` reads R^T (v - u): the ground velocity in still air, and less the wind (in body
    axes) in a uniform wind, after a reset and after a step."""
    from taichi_insect.rl.env.body_frame import rotate_into_body

    wind_m_s = [0.3, -0.2, 0.05]
    for wind in (None, {"kind": "uniform", "velocity_m_s": wind_m_s}):
        cfg = EnvConfig(task="goal", num_envs=3, species=("hoverfly",)).replace(
            simulation={"wind": wind}, events={"spawn_speed_m_s": {"hoverfly": 0.5}},
            observation={"state": ["velocity", "airspeed"]})
        env = InsectVectorEnv(cfg)
        obs, _ = env.reset(seed=1)
        for _ in range(2):
            q = env.sim.quaternion.double()
            air = torch.zeros(3, dtype=torch.float64) if wind is None else torch.tensor(wind_m_s).double()
            expected = rotate_into_body(q, env.sim.velocity.double() - air)
            state = torch.as_tensor(obs["state"]).double()
            assert torch.allclose(state[:, 3:6], expected, atol=1e-5)
            assert (wind is None) == torch.allclose(state[:, :3], state[:, 3:6], atol=1e-5)
            obs, *_ = env.step(trim_actions(env))


def test_a_spawn_into_the_wind_faces_the_air_at_its_level_trim_and_rests_over_the_ground(f32):
    """events.spawn_into_wind: in a uniform 0.5 m/s wind the hoverflies spawn at rest over the
    ground, their body x axis's horizontal part pointing into the air (the heading -W / |W|), at
    the level-flight trim of 0.5 m/s (trim_command's pitch and frequency: 0.5 is on the grid); at
    0.25 m/s (between grid speeds) the pitch lies between the two grid trims'. In still air the
    option changes nothing, bit for bit."""
    from taichi_insect.physics.frames import euler_from_quat
    from taichi_insect.physics.kinematics import FREQ_CMD
    from taichi_insect.rl.env.trim_commands import in_range_hz, trim_command

    def spawned(wind, into):
        env = InsectVectorEnv(recover_config(n=4, wind=wind, events={"push_peak_deg": dict(PUSHES),
                                                                    "spawn_into_wind": into}))
        env.reset(seed=5)
        return env

    still = [spawned(None, into) for into in (False, True)]
    assert torch.equal(still[0].sim.state, still[1].sim.state)
    assert torch.equal(still[0].sim.wingbeat, still[1].sim.wingbeat)
    cfg = still[0].config
    sp = still[0].sim.species[0]
    for speed, direction in ((0.5, [0.6, 0.8]), (0.25, [-1.0, 0.0])):
        wind = {"kind": "uniform", "velocity_m_s": [speed * direction[0], speed * direction[1], 0.0]}
        env, plain = spawned(wind, True), spawned(wind, False)
        _, pitch, yaw = euler_from_quat(env.sim.quaternion.double().numpy()).T
        assert np.abs(env.sim.velocity.double().numpy()).max() == 0.0
        assert np.allclose(np.cos(yaw), -direction[0], atol=1e-6)
        assert np.allclose(np.sin(yaw), -direction[1], atol=1e-6)
        trims = [trim_command(sp.path, cfg.simulation.model, cfg.simulation.kinematics, cfg.physics, v)
                 for v in ((0.5,) if speed == 0.5 else (0.2, 0.3))]
        if speed == 0.5:
            assert np.allclose(pitch, trims[0].body_pitch_rad, atol=1e-6)
            f = env.sim.wingbeat[:, :, FREQ_CMD].double().numpy()
            assert np.allclose(f, in_range_hz(trims[0].frequency_hz, sp), rtol=1e-12)
        else:
            lo, hi = sorted(t.body_pitch_rad for t in trims)
            assert np.all((pitch > lo) & (pitch < hi))
        _, plain_pitch, plain_yaw = euler_from_quat(plain.sim.quaternion.double().numpy()).T
        assert np.all(np.abs(plain_yaw) <= 0.25 + 1e-6)  # the spawn's own heading without it
        assert not np.allclose(plain_pitch, pitch, atol=1e-3)
