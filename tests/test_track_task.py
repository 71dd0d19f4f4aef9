"""The `track` task built for imitating real flights (issue 39): episodes that start on their
reference in its state, run to its end, end when the fly strays past the bound; the reference's
next points in the observation; the tracking reward; and `eval`'s figures, which cannot look
perfect by failing."""

import math

import numpy as np
import pytest
import torch

from taichi_insect.rl.env import trajectories
from taichi_insect.rl.env.body_frame import rotate_into_body

SPEED_M_S, RADIUS_M, DURATION_S = 0.12, 0.02, 0.9


def _circle_csv(path, duration_s=DURATION_S, rate_hz=100.0):
    """A level circle at SPEED_M_S of radius RADIUS_M, sampled at rate_hz: velocity and heading known
    in closed form."""
    t = np.arange(0.0, duration_s + 1e-9, 1.0 / rate_hz)
    w = SPEED_M_S / RADIUS_M
    rows = ["time_s,x_m,y_m,z_m"] + [f"{ti:.6f},{RADIUS_M * math.sin(w * ti):.9f},"
                                     f"{RADIUS_M * (1 - math.cos(w * ti)):.9f},{0.01 * ti:.9f}" for ti in t]
    path.write_text("\n".join(rows) + "\n")
    return path


def _env(tmp_path, n=4, **task_options):
    from taichi_insect.rl import make

    csv = _circle_csv(tmp_path / "circle.csv")
    opts = {"trajectory": str(csv), **task_options}
    return make("track", species=("drosophila",), num_envs=n, action_set="extended",
                simulation={"control_wingbeats": {"drosophila": 1.0}}, task_options=opts,
                rewards={"tracking": 1.0, "alive": 1.0})


def test_an_episode_starts_on_its_reference_in_its_state_and_lasts_to_its_end(tmp_path, f32):
    """At the reset every fly is at its reference point, moving with the reference's velocity and
    heading along it; each episode's limit is the reference time left from its start (random
    starts), at most the configured limit; the targets follow the reference from the start."""
    env = _env(tmp_path, n=6, track_start="random", track_min_s=0.2)
    env.reset(seed=5)
    ref = env.task_data["drosophila"][0]
    start_s = env.episode_reference[:, 1].cpu().numpy()
    assert (start_s > 0).all() and (start_s <= DURATION_S - 0.2 + 1e-9).all() and len(set(start_s)) == 6
    assert float(env.distance_m().max()) < 1e-6
    period = float(env.period[0])
    for i in range(6):
        v = trajectories.velocity_at(ref, start_s[i])
        assert np.allclose(env.sim.velocity[i].double().numpy(), v, atol=1e-5)
        assert abs(np.linalg.norm(v[:2]) - SPEED_M_S) < 0.01 * SPEED_M_S  # the circle's chord slope
        body_x = rotate_into_body(env.sim.quaternion[i:i + 1].double(), torch.tensor([[v[0], v[1], 0.0]]))
        assert float(body_x[0, 1].abs()) < 1e-6 * SPEED_M_S + 1e-9  # heading along the velocity
        assert int(env.max_steps[i]) == math.floor((DURATION_S - start_s[i]) / period + 1e-9)
        times = np.arange(env.t_max + 1) * period
        want = trajectories.sample_from(ref, start_s[i], times) + env.targets[i, 0].numpy()
        assert np.abs(env.targets[i].numpy() - want).max() < 1e-9
    assert (env.max_steps <= env.limit_steps).all()
    assert int(env.steps.max()) == 0  # no random clock: the random start desynchronises


def test_the_episode_truncates_at_the_reference_end_and_a_stray_ends_by_track_lost(tmp_path, f32):
    """With a bound far away the trim-held fly flies to its reference's end (truncated there); with
    a bound of 0.5 body lengths it is terminated by track_lost at the first step beyond it."""
    env = _env(tmp_path, n=2, track_bound_body_lengths=1e5)
    env.reset(seed=1)
    steps = int(env.max_steps[0])
    for k in range(steps):
        _, _, term, trunc, _ = env.step(env.trim_action.float())
        assert not term.any()
        assert bool(trunc.all()) == (k == steps - 1)
    env = _env(tmp_path, n=2, track_bound_body_lengths=0.5)
    env.reset(seed=1)
    bound = 0.5 * 0.0025
    for _ in range(steps):
        before = env.distance_m().clone()
        _, _, term, _, info = env.step(env.trim_action.float())
        d = info["distance_m"].double()
        assert torch.equal(term, d > bound)
        if term.any():
            assert (before[term] <= bound).all()
            break
    assert term.any()


def test_reference_ahead_is_the_reference_k_spacings_ahead_in_the_body_frame(tmp_path, f32):
    """The observed points against the reference itself (NumPy, in float64): relative positions in
    body lengths and velocities over the top speed, rotated into the body frame."""
    from taichi_insect.rl.env import observations
    from taichi_insect.rl.env.body_frame import rotation_matrices

    env = _env(tmp_path, n=3, track_ahead=4, track_ahead_s=0.013)
    env.reset(seed=2)
    for _ in range(7):
        env.step(env.trim_action.float())
    q = env.sim.quaternion.double()
    frame = observations.BodyFrame(q, rotation_matrices(q))
    got = observations.reference_ahead(env, frame).numpy().reshape(3, 4, 6)
    ref = env.task_data["drosophila"][0]
    period, top = float(env.period[0]), float(env.stats["v_max"][0])
    for i in range(3):
        t = int(env.steps[i]) * period + 0.013 * np.arange(1, 5)
        origin = env.targets[i, 0].numpy()
        want_pos = trajectories.sample_from(ref, float(env.episode_reference[i, 1]), t) + origin
        rel = want_pos - env.sim.position[i].double().numpy()
        r = rotation_matrices(q[i:i + 1])[0].numpy()
        assert np.abs(got[i, :, :3] - rel @ r / 0.0025).max() < 0.02  # linear between control steps
        v = np.array([trajectories.velocity_at(ref, float(env.episode_reference[i, 1]) + tk) for tk in t])
        assert np.abs(got[i, :, 3:] - v @ r / top).max() < 0.05
    assert env.single_observation_space["state"].shape[0] == 4 * 6 + 21  # the default: 3 x 5, 6 commands
    assert "reference_ahead" not in _env(tmp_path, n=1, track_observe_ahead=False).observation_terms


def test_the_tracking_reward_is_a_gaussian_in_body_lengths(tmp_path, f32):
    env = _env(tmp_path, n=3)
    env.reset(seed=4)
    for _ in range(5):
        _, _, _, _, info = env.step(env.trim_action.float())
    d = info["distance_m"].double()
    k = env.reward_names.index("tracking")
    want = torch.exp(-d * d / (2 * 0.0025 ** 2))
    assert torch.allclose(info["reward_terms"][:, k].double(), want, rtol=1e-5, atol=1e-7)


def test_the_track_velocity_reward_scores_the_velocity_over_the_interval(tmp_path, f32):
    """`track_velocity`: exp(-|u|^2 / (2 s_v^2)), u the reference's velocity over the control
    interval less the insect's, both from their positions at the interval's ends (recomputed
    here from the env's targets and the simulator's positions, not from the term's inputs)."""
    from taichi_insect.rl import make

    csv = _circle_csv(tmp_path / "circle.csv")
    env = make("track", species=("drosophila",), num_envs=3, action_set="extended",
               simulation={"control_wingbeats": {"drosophila": 1.0}}, task_options={"trajectory": str(csv)},
               rewards={"tracking": 1.0, "track_velocity": 0.5},
               reward_settings={"track_velocity_tolerance_m_s": 0.02})
    env.reset(seed=5)
    for _ in range(3):
        p0, ref0 = env.sim.position.double().clone(), env.target_ahead(0).clone()
        _, _, term, trunc, info = env.step(env.trim_action.float())
        assert not bool((term | trunc).any())
        period = env.period.double()[:, None]
        u = (env.target_ahead(0) - ref0) / period - (env.sim.position.double() - p0) / period
        want = torch.exp(-(u * u).sum(-1) / (2 * 0.02 ** 2))
        got = info["reward_terms"][:, env.reward_names.index("track_velocity")].double()
        assert torch.allclose(got, want, rtol=1e-5, atol=1e-7), (got, want)
    assert float(want.min()) < 0.99  # the trim does not follow the circle's velocity: the term is not ~1


def test_in_order_flies_each_reference_once_from_its_beginning(f32):
    """`eval`'s order on real flights: sub-environment i flies held-out segment i, from its start."""
    from taichi_insect.analysis import fidelity
    from taichi_insect.rl import make

    if not fidelity.DATASETS["flydra"].exists():
        pytest.skip("the flydra tracks live in ../shared beside the checkout")
    segments = trajectories.real_flight_segments("flydra:test")
    env = make("track", species=("drosophila",), num_envs=len(segments),
               task_options={"trajectory": "flydra:test", "track_order": "in_order"})
    env.reset(seed=9)
    assert env.episode_reference[:, 0].tolist() == list(range(len(segments)))
    assert (env.episode_reference[:, 1] == 0).all()
    period = float(env.period[0])
    for i, seg in enumerate(segments):
        assert int(env.max_steps[i]) == min(int(env.limit_steps[i]),
                                            math.floor(seg["time_s"][-1] / period + 1e-9))


def test_track_with_shared_worlds_is_refused(tmp_path, f32):
    """Episodes with their own limits cannot share a world's one clock and limit."""
    from taichi_insect.rl import make

    with pytest.raises(ValueError, match="own time limit.*insects_per_world = 1"):
        make("track", species=("drosophila",), num_envs=4, simulation={"insects_per_world": 2},
             task_options={"trajectory": str(_circle_csv(tmp_path / "c.csv"))})


def test_the_episode_limits_survive_a_snapshot(tmp_path, f32):
    env = _env(tmp_path, n=3, track_start="random")
    env.reset(seed=6)
    state = env.get_state()
    limits = env.max_steps.clone()
    env.reset(seed=7)
    assert not torch.equal(env.max_steps, limits)
    env.set_state(state)
    assert torch.equal(env.max_steps, limits)


def test_eval_of_a_policy_that_strays_at_once_reports_failure_not_zero_error(tmp_path, capsys, f32):
    """A bound of 0.1 body lengths: every episode ends by track_lost within a few steps. `eval`
    reports almost none of the reference time flown, NaN (never 0) second-half tracking errors,
    and per-episode records; the reference file pairs with the flights."""
    import json

    from taichi_insect.apps.rl_cli import main

    csv = _circle_csv(tmp_path / "circle.csv")
    run = tmp_path / "run"
    assert main(["train", "--task", "track", "--species", "drosophila", "--num-envs", "2",
                 "--total-timesteps", "16", "--num-steps", "8", "--run-dir", str(run), "--no-progress",
                 "--set", f"env.trajectory={json.dumps(str(csv))}", "--set", "env.action_set=extended",
                 "--json"]) == 0
    capsys.readouterr()
    out = tmp_path / "flights.csv"
    assert main(["eval", str(run), "--episodes", "3", "--json", "--tracks-out", str(out),
                 "--env", 'task_options={"track_bound_body_lengths": 0.1}']) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    tr = res["tracking"]
    assert tr["episodes_scored"] == 3 and tr["reference_time_flown_fraction"] < 0.2
    assert all(e["ended_by"] == "track_lost" for e in tr["episodes"])
    assert res["success_rate"] == 0.0
    assert res["tracking_error_body_lengths"]["episodes"] == 0
    median = res["tracking_error_body_lengths"]["median"]
    assert median is None or math.isnan(median)
    assert all(e["start_s"] == 0.0 for e in tr["episodes"])  # eval flies references from their beginning
    flights = np.genfromtxt(out, delimiter=",", names=True)
    refs = np.genfromtxt(res["reference_tracks_out"], delimiter=",", names=True)
    assert np.array_equal(flights["obj_id"], refs["obj_id"])
    assert np.array_equal(flights["time_s"], refs["time_s"])
    first = flights["time_s"] == 0  # each episode starts on its reference
    for axis in ("x_m", "y_m", "z_m"):
        assert np.abs(flights[axis][first] - refs[axis][first]).max() < 1e-6


def test_eval_flies_the_hand_written_baseline_in_the_checkpoints_env(tmp_path, capsys, f32):
    """`eval --controller tracking`: the cascade of rl/baselines flies the same episodes as the
    policy would, scored the same way; it follows the circle far longer than the constant trim."""
    import json

    from taichi_insect.apps.rl_cli import main

    csv = _circle_csv(tmp_path / "circle.csv")
    run = tmp_path / "run"
    assert main(["train", "--task", "track", "--species", "drosophila", "--num-envs", "2",
                 "--total-timesteps", "16", "--num-steps", "8", "--run-dir", str(run), "--no-progress",
                 "--set", f"env.trajectory={json.dumps(str(csv))}", "--set", "env.action_set=extended",
                 "--set", 'env.simulation.control_wingbeats={"drosophila": 1.0}', "--json"]) == 0
    capsys.readouterr()
    flown = {}
    for name in ("tracking", "trim"):
        assert main(["eval", str(run), "--episodes", "2", "--json", "--controller", name]) == 0
        res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert res["controller"] == name and res["tracking"]["episodes_scored"] == 2
        flown[name] = res["tracking"]["reference_time_flown_fraction"]
    assert flown["tracking"] > 0.9 and flown["trim"] < 0.5
    residual = tmp_path / "residual"  # a residual policy's env: the controller alone, not on top of its base
    assert main(["train", "--task", "track", "--species", "drosophila", "--num-envs", "2",
                 "--total-timesteps", "16", "--num-steps", "8", "--run-dir", str(residual), "--no-progress",
                 "--set", f"env.trajectory={json.dumps(str(csv))}",
                 "--set", 'env.action={"term": "extended", "residual": "tracking"}',
                 "--set", 'env.simulation.control_wingbeats={"drosophila": 1.0}', "--json"]) == 0
    capsys.readouterr()
    for name in ("tracking", "trim"):
        assert main(["eval", str(residual), "--episodes", "2", "--json", "--controller", name]) == 0
        res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert res["tracking"]["reference_time_flown_fraction"] == flown[name], name
    _refuses_a_changed_residual_base(residual, tmp_path)


def _refuses_a_changed_residual_base(run, tmp_path):
    """The residual run's checkpoint records the cascade it corrects (residual.fingerprint); the
    same checkpoint with one recorded gain changed is refused at load, naming the setting."""
    import dataclasses

    from taichi_insect.errors import DataFileError
    from taichi_insect.rl.baselines import CascadeGains
    from taichi_insect.rl.ppo import checkpoint as ckpt
    from taichi_insect.rl.ppo.policy import load_env

    data = ckpt.load(run)
    assert data["residual_base"] == {"name": "tracking", "gains": dataclasses.asdict(CascadeGains())}
    load_env(run, num_envs=1)  # today's controller: accepted
    old = CascadeGains().attitude_hz
    data["residual_base"]["gains"]["attitude_hz"] = old - 2.0
    changed = tmp_path / "changed.pt"
    ckpt.save(changed, data)
    with pytest.raises(DataFileError, match=f"residual_base.*attitude_hz {old - 2.0!r} -> {old!r}"):
        load_env(changed, num_envs=1)


def test_a_zero_residual_flies_as_the_controller_alone_and_resumes_exactly(tmp_path, f32):
    """action.residual = "tracking": the neutral action is 0 and flies exactly as the cascade does
    in a plain env; a snapshot taken mid-episode resumes bit for bit (the controller's state in it)."""
    from taichi_insect.rl.baselines import TrackingController

    plain = _env(tmp_path, n=3)
    ctrl = TrackingController(plain)
    res = _residual_env(tmp_path)
    assert torch.equal(res.trim_action, torch.zeros_like(res.trim_action))
    plain.reset(seed=3)
    res.reset(seed=3)
    for k in range(12):
        plain.step(ctrl.act())
        res.step(torch.zeros(3, 6))
        if k == 5:
            state = res.get_state()
    assert torch.equal(plain.sim.position, res.sim.position)
    after = res.sim.position.clone()
    res.set_state(state)
    for _ in range(6):
        res.step(torch.zeros(3, 6))
    assert torch.equal(res.sim.position, after)
    with pytest.raises(ValueError, match="needs action.term in"):
        _residual_env(tmp_path, term="paper")


def _residual_env(tmp_path, term="extended"):
    from taichi_insect.rl import make

    csv = _circle_csv(tmp_path / "circle.csv")
    return make("track", species=("drosophila",), num_envs=3, action={"term": term, "residual": "tracking"},
                simulation={"control_wingbeats": {"drosophila": 1.0}}, task_options={"trajectory": str(csv)},
                rewards={"tracking": 1.0, "alive": 1.0})


def _ref(t, p):
    return {"time_s": np.asarray(t, float), "position_m": np.asarray(p, float), "track_id": 0}


def test_window_accelerations_are_the_closed_form_acceleration():
    """A circle at speed V and radius R accelerates at V^2 / R everywhere, a uniform acceleration
    a along x at a; a straight line at constant speed not at all (np.gradient is exact for these
    at interior samples; the one-sided ends are left out)."""
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    w = SPEED_M_S / RADIUS_M
    circle = _ref(t, np.stack([RADIUS_M * np.sin(w * t), RADIUS_M * (1 - np.cos(w * t)), 0 * t], 1))
    got = trajectories.window_accelerations(circle, 0.2)[2:-25]
    assert np.allclose(got, SPEED_M_S ** 2 / RADIUS_M, rtol=0.01)  # second differences: O((w dt)^2)
    accel = _ref(t, np.stack([0.5 * 3.0 * t ** 2, 0 * t, 0 * t], 1))
    assert np.allclose(trajectories.window_accelerations(accel, 0.2)[2:-25], 3.0, rtol=1e-9)
    line = _ref(t, np.stack([0.1 * t, 0.05 * t, 0 * t], 1))
    assert np.abs(trajectories.window_accelerations(line, 0.2)).max() < 1e-9


def test_hard_starts_weight_each_start_by_the_acceleration_ahead():
    """Of a straight line and a line with one turn, the hard draw never starts on the straight
    line, and on the turning one only where the turn lies within track_min_s ahead; a reference
    shorter than track_min_s offers its first sample only."""
    from taichi_insect.rl.env.tasks import Track

    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    straight = _ref(t, np.stack([0.1 * t, 0 * t, 0 * t], 1))
    turn_at = 0.6  # a right-angle corner: +x, then +y
    corner = _ref(t, np.stack([0.1 * np.minimum(t, turn_at), 0.1 * np.maximum(t - turn_at, 0), 0 * t], 1))
    short = _ref(t[:10], np.stack([0.1 * t[:10], 0 * t[:10], 0 * t[:10]], 1))
    refs, task = [straight, corner, short], Track()
    index, start, cumulative = Track.hard_starts(refs, 0.2)
    assert np.bincount(index).tolist() == [81, 81, 1]  # starts leaving 0.2 s (t <= 0.8), short: one
    picks = [task.hard_start(refs, 0.2, u) for u in (np.arange(1000) + 0.5) / 1000]
    assert all(ref is corner for ref, _ in picks)
    starts = np.array([s for _, s in picks])
    assert starts.min() >= turn_at - 0.2 - 0.02 and starts.max() <= turn_at + 0.02


def test_the_hard_share_draws_only_in_training_and_leaves_eval_as_it_was(tmp_path, f32):
    """With track_hard_share 1 every training start is a start sample of the reference leaving
    track_min_s; under eval's options (in_order, from the beginning) the share is not read."""
    env = _env(tmp_path, n=6, track_start="random", track_min_s=0.2, track_hard_share=1.0)
    env.reset(seed=5)
    start_s = env.episode_reference[:, 1].cpu().numpy()
    assert (start_s <= DURATION_S - 0.2 + 1e-9).all() and len(set(start_s)) > 1
    assert np.allclose(start_s * 100, np.round(start_s * 100), atol=1e-6)  # on the 100 Hz samples
    assert float(env.distance_m().max()) < 1e-6
    eval_env = _env(tmp_path, n=3, track_order="in_order", track_hard_share=1.0)
    eval_env.reset(seed=5)
    assert (eval_env.episode_reference[:, 1] == 0).all()


def test_the_hard_share_is_checked():
    from taichi_insect.rl.env.config_sections import TaskOptions

    with pytest.raises(ValueError, match="track_hard_share"):
        TaskOptions(track_hard_share=1.5)
