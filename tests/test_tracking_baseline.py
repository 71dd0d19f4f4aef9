"""The hand-written tracking baseline (rl/baselines): the measured effectiveness has the signs and
structure of a left-right symmetric insect, the allocation inverts it, the controller's actions
keep the env's contract, and a short hover holds the start point far better than the trim."""

import math

import numpy as np
import pytest
import torch

from taichi_insect.rl.baselines import ConstantTrim, TrackingController
from taichi_insect.rl.baselines.allocation import allocation
from taichi_insect.rl.baselines.effectiveness import ACTIONS, of_env
from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.vector_env import InsectVectorEnv

A_L, A_R, F_L, F_R, O_L, O_R = range(6)
FX, FY, FZ, MX, MY, MZ = range(6)


def fly_env(n, task="hover", seconds=0.2, action="extended"):
    cfg = EnvConfig().replace(task=task, species=["drosophila"], num_envs=n, seed=3, action={"term": action},
                              simulation={"control_wingbeats": {"drosophila": 1.0}},
                              termination={"episode_seconds": {"drosophila": seconds}})
    return InsectVectorEnv(cfg)


@pytest.fixture(scope="module")
def env(f32):
    return fly_env(8)


@pytest.fixture(scope="module")
def eff(env):
    return of_env(env)


def test_the_effectiveness_is_measured_once_and_left_right_symmetric(env, eff):
    assert of_env(env) is eff  # cached
    b, w, wl = eff.matrix, eff.weight_N, eff.weight_N * env.body_length_m()[0].item()
    assert b.shape == (6, len(ACTIONS)) and np.isfinite(b).all()
    for left, right in ((A_L, A_R), (F_L, F_R), (O_L, O_R)):
        sym, anti = b[:, left] + b[:, right], b[:, left] - b[:, right]
        assert abs(sym[FY]) < 1e-4 * w and np.abs(sym[[MX, MZ]]).max() < 1e-4 * wl
        assert np.abs(anti[[FX, FZ]]).max() < 1e-4 * w and abs(anti[MY]) < 1e-4 * wl
    # the trim holds the weight (along its thrust axis) with no torque
    assert abs(np.linalg.norm(eff.wrench[:3]) / w - 1) < 0.01
    assert np.abs(eff.wrench[3:]).max() < 1e-3 * wl


def test_amplitude_and_frequency_lift_roll_and_offset_pitches(env, eff):
    b, w, wl = eff.matrix, eff.weight_N, eff.weight_N * env.body_length_m()[0].item()
    pitch = env.spawn.pitch[0]
    rot = np.array([[math.cos(pitch), 0, -math.sin(pitch)], [0, 1, 0], [math.sin(pitch), 0, math.cos(pitch)]])
    up = (rot @ b[:3])[2]  # d (world vertical force) / d action at the trim attitude
    assert up[A_L] + up[A_R] > 0.1 * w and up[F_L] + up[F_R] > 0.1 * w  # both sides up: more lift
    assert abs(up[O_L] + up[O_R]) < 0.05 * w
    # more left amplitude: the left side rises, a positive (right-wing-down) roll torque about body x
    assert b[MX, A_L] - b[MX, A_R] > 0.05 * wl
    # both strokes moved toward the tail: a nose-down (positive, about body y) pitch torque that
    # outweighs the amplitude's and the frequency's
    assert b[MY, O_L] + b[MY, O_R] > 0.1 * wl
    assert b[MY, O_L] > 3 * max(abs(b[MY, A_L]), abs(b[MY, F_L]))
    # the body's rates are damped (the flapping counter-torque) and its motion resisted
    assert (np.diag(eff.rate[3:]) < 0).all() and (np.diag(eff.velocity[:3]) < 0).all()


def test_the_allocation_gives_the_asked_thrust_and_tilt_torque_with_one_frequency(eff):
    a = allocation(eff)
    np.testing.assert_allclose(a.rows @ a.inverse, np.eye(3), atol=1e-9)
    np.testing.assert_array_equal(a.inverse[F_L], a.inverse[F_R])
    np.testing.assert_allclose(a.frame.T @ a.frame, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(a.frame[:, 2], eff.thrust_axis)


def test_actions_are_finite_in_range_of_the_right_shape_far_from_the_trim(env):
    env.reset(seed=5, options={"randomize_clocks": False})
    ctrl = TrackingController(env)
    gen = torch.Generator().manual_seed(0)
    for k in range(6):
        if k == 3:  # shove the bodies: rates, velocities and attitudes far from hover
            shove = torch.randn(env.num_envs, 6, generator=gen) * 3.0
            env.sim.state[:, 7:13] += shove.to(env.sim.state.dtype)
        a = ctrl.act(env.obs)
        assert a.shape == (env.num_envs, 6) and a.dtype.is_floating_point and a.device == env.device
        assert torch.isfinite(a).all() and (a.abs() <= 1.0).all()
        env.step(a)


def test_a_short_hover_holds_the_start_point_far_better_than_the_trim(env):
    def rms_error(policy):
        env.reset(seed=7, options={"randomize_clocks": False})
        sq = []
        for _ in range(int(env.max_steps.max())):
            _, _, term, trunc, info = env.step(policy.act(env.obs))
            assert not bool(term.any())
            sq.append(info["distance_m"].double() ** 2)
        return torch.stack(sq).mean(0).sqrt()

    trim, ctrl = rms_error(ConstantTrim(env)), rms_error(TrackingController(env))
    assert float(ctrl.max()) < 0.002  # 2 mm, under a body length
    assert float(ctrl.mean()) < 0.1 * float(trim.mean())


def test_the_extended_actions_are_required(f32):
    with pytest.raises(ValueError, match="extended"):
        TrackingController(fly_env(2, action="paper"))


CIRCLE_SPEED, CIRCLE_RADIUS = 0.12, 0.03
"""The level circle reference of the feed-forward and half-wingbeat tests (m/s, m)."""


def circle_env(tmp_path, beats: float, latches: int, n: int = 3):
    """The fruit fly on a level circle (0.12 m/s, radius 3 cm) at `beats` wingbeats a decision."""
    speed, radius = CIRCLE_SPEED, CIRCLE_RADIUS
    t = np.arange(0.0, 1.0 + 1e-9, 0.01)
    w = speed / radius
    rows = ["time_s,x_m,y_m,z_m"] + [f"{ti:.6f},{radius * math.sin(w * ti):.9f},"
                                     f"{radius * (1 - math.cos(w * ti)):.9f},0" for ti in t]
    (tmp_path / "circle.csv").write_text("\n".join(rows) + "\n")
    cfg = EnvConfig(task="track").replace(
        species=("drosophila",), num_envs=n, action_set="extended", seed=5,
        simulation={"control_wingbeats": {"drosophila": beats},
                    "latches_per_wingbeat": {"drosophila": latches}},
        task_options={"trajectory": str(tmp_path / "circle.csv")})
    return InsectVectorEnv(cfg)


def test_the_acceleration_feedforward_is_the_references_acceleration_ahead(tmp_path, f32):
    """On a level circle flown at V and radius R the reference accelerates at V^2 / R toward the
    centre: the feed-forward (share 1, the default, 20 ms window) is that vector within the
    chord's error; with share 0.5 half of it, and with 0 the controller asks for none."""
    from taichi_insect.rl.baselines import CascadeGains

    speed, radius = CIRCLE_SPEED, CIRCLE_RADIUS
    env = circle_env(tmp_path, 1.0, 1)
    env.reset(seed=3)
    assert TrackingController(env, CascadeGains(acceleration_feedforward=0.0))._acceleration_ahead() is None
    a = TrackingController(env)._acceleration_ahead()  # the default: the full feed-forward
    assert np.allclose(a.norm(dim=-1).numpy(), speed ** 2 / radius, rtol=0.03)
    v = env.target_velocity()
    assert float((a * v).sum(-1).abs().max()) < 0.1 * float(a.norm(dim=-1).min() * v.norm(dim=-1).min())
    half = TrackingController(env, CascadeGains(acceleration_feedforward=0.5))._acceleration_ahead()
    assert torch.allclose(half, 0.5 * a)


def test_half_wingbeat_decisions_get_the_stiffer_cascade_and_track_closer(tmp_path, f32):
    """gains.default_gains: decisions every half wingbeat with two latches a wingbeat get
    HALF_WINGBEAT (stiffer loops, wider limits), one decision per wingbeat keeps CascadeGains();
    on the circle the half-wingbeat cascade's mean distance over 0.3 s is below the other's
    (measured on the training flights: median 0.085 against 0.19 body lengths, docs/training.md)."""
    from taichi_insect.rl.baselines.gains import HALF_WINGBEAT, CascadeGains

    errors = {}
    for beats, latches, expected in ((1.0, 1, CascadeGains()), (0.5, 2, HALF_WINGBEAT)):
        env = circle_env(tmp_path, beats, latches)
        controller = TrackingController(env)
        assert controller.gains == expected
        env.reset(seed=5)
        dist, steps = [], int(round(0.3 / float(env.control_period_s().mean())))
        for _ in range(steps):
            env.step(controller.act())
            dist.append((env.target_m() - env.sim.position.double()).norm(dim=-1))
        errors[beats] = float(torch.stack(dist).mean())
    assert HALF_WINGBEAT.attitude_hz > CascadeGains().attitude_hz
    assert errors[0.5] < errors[1.0], errors
