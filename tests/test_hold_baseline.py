"""The hand-written hold baseline of the `recover` task (rl/baselines/hold_controller.py): the
`steering` effectiveness extends the extended one, its feathering difference twists the body about
the thrust axis, the heading allocation inverts the four rows, and after a yaw push the hold
controller brings the heading back where the tracking cascade (heading free) does not."""

import numpy as np
import pytest
import torch

from taichi_insect.rl.baselines import HoldController, TrackingController
from taichi_insect.rl.baselines.allocation import HEADING_INPUTS, allocation
from taichi_insect.rl.baselines.effectiveness import STEERING_ACTIONS, of_env
from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.vector_env import InsectVectorEnv
from taichi_insect.rl.eval.evaluate import evaluate

FX, FY, FZ, MX, MY, MZ = range(6)
R_L, R_R = STEERING_ACTIONS.index("r_l"), STEERING_ACTIONS.index("r_r")
HALF_BEAT = {"control_wingbeats": {"drosophila": 0.5}, "latches_per_wingbeat": {"drosophila": 2}}


def fly_env(n, action, **events):
    cfg = EnvConfig().replace(task="recover", species=["drosophila"], num_envs=n, seed=5,
                              action={"term": action},
                              simulation=HALF_BEAT, termination={"episode_seconds": {"drosophila": 0.3}},
                              events={"push_start_s": [0.05, 0.06], **events})
    return InsectVectorEnv(cfg)


@pytest.fixture(scope="module")
def envs(f32):
    return fly_env(4, "extended"), fly_env(4, "steering")


def test_the_steering_effectiveness_extends_the_extended_one(envs):
    ext, steer = (of_env(e) for e in envs)
    assert steer.matrix.shape == (6, len(STEERING_ACTIONS))
    np.testing.assert_allclose(steer.matrix[:, :6], ext.matrix, rtol=1e-6, atol=1e-18)
    np.testing.assert_allclose(steer.wrench, ext.wrench, rtol=1e-6, atol=1e-18)
    # the feathering difference: a torque about the thrust axis t3, several times that about t1,
    # with (to first order) no change of the lift and drag
    anti = steer.matrix[:, R_L] - steer.matrix[:, R_R]
    t1, t2, t3 = allocation(steer, heading=True).frame.T
    assert abs(t3 @ anti[3:]) > 5 * abs(t1 @ anti[3:])
    assert np.abs(anti[[FX, FZ]]).max() < 1e-3 * steer.weight_N


def test_the_heading_allocation_inverts_its_four_rows_and_needs_steering(envs):
    ext, steer = (of_env(e) for e in envs)
    a = allocation(steer, heading=True)
    assert a.inverse.shape == (10, 4)
    np.testing.assert_allclose(a.rows @ a.inverse, np.eye(4), atol=1e-6)
    # only the extended inputs and the feathering difference move; the stroke plane stays at its trim
    assert np.abs(a.inverse[6:8]).max() == 0.0
    np.testing.assert_allclose(a.inverse[R_L], -a.inverse[R_R])
    assert HEADING_INPUTS.shape == (10, 6)
    with pytest.raises(ValueError, match="steering"):
        allocation(ext, heading=True)
    # without the heading, a steering env allocates as the extended one, its biases at the trim
    np.testing.assert_allclose(allocation(steer).inverse[:6], allocation(ext).inverse, rtol=1e-6)
    assert np.abs(allocation(steer).inverse[6:]).max() == 0.0


def test_the_hold_controller_brings_the_heading_back_after_yaw_pushes(f32):
    """Through `eval --controller` on a checkpoint whose policy flies other actions (extended):
    the controller is scored with the checkpoint's reward weights, its network is not built."""
    path = "taichi_insect/data/policies/drosophila_recover.pt"
    common = dict(episodes=6, seed=21, simulation={"wind": {"kind": "still"}, **HALF_BEAT},
                  action={"term": "steering", "delay_ms": [0.0, 0.0]}, sensors={"state_noise": {}},
                  events={"randomise": {}, "push_peak_deg": {"yaw": 90.0}, "push_start_s": [0.02, 0.03]},
                  termination={"episode_seconds": {"drosophila": 0.3}})
    hold = evaluate(path, controller="hold", **common)["recovery"]["yaw"]
    free = evaluate(path, controller="tracking", **common)["recovery"]["yaw"]
    assert hold["pushes"] == free["pushes"] == 6
    assert hold["recovered_rate"] >= 5 / 6 and free["recovered_rate"] <= 1 / 6


def test_the_hold_controller_holds_the_reference_heading(envs):
    env = envs[1]
    c = HoldController(env)
    assert isinstance(c, TrackingController) and c.inverse.shape == (4, 10, 4)
    env.reset(seed=3)
    a = c.act()
    assert a.shape == (4, 10) and bool(a.abs().le(1.0).all())


def test_a_zero_residual_on_the_hold_flies_as_the_hold_alone_with_the_delay(f32):
    """action.residual = "hold" with the muscle delay: the delay acts on the commanded action (the
    controller's and the policy's together), its queue starting at the wings' trim, so a zero
    residual flies bit for bit as the controller alone in a plain env with the same delays."""
    from taichi_insect.rl import make

    kw = dict(species=["drosophila"], num_envs=4, seed=7, simulation=HALF_BEAT,
              events={"push_peak_deg": {"roll": 100.0}, "push_start_s": [0.02, 0.03]},
              termination={"episode_seconds": {"drosophila": 0.1}})
    plain = make("recover", action={"term": "steering", "delay_ms": [0.0, 5.0]}, **kw)
    res = make("recover", action={"term": "steering", "delay_ms": [0.0, 5.0], "residual": "hold"}, **kw)
    assert res.trim_action.abs().max() == 0 and torch.equal(res.wing_trim_action, plain.trim_action)
    hold = HoldController(plain)
    plain.reset(seed=7)
    res.reset(seed=7)
    assert torch.equal(plain.delay_steps, res.delay_steps) and len(set(plain.delay_steps.tolist())) > 1
    for _ in range(30):
        plain.step(hold.act())
        res.step(torch.zeros(4, 10))
    assert torch.equal(plain.sim.position, res.sim.position)
    with pytest.raises(ValueError, match="needs action.term in"):
        make("recover", action={"term": "extended", "residual": "hold"}, **kw)


def test_the_wind_schedule_changes_nothing_in_still_air_and_holds_the_point_closer_in_wind(f32):
    """In still air the hold's wind schedule (HoldGains.wind_*) is off: the same actions, bit for
    bit, as the hold without a schedule (wind_advance_ratio None). In a steady 0.5 m/s wind, spawned into
    the wind (events.spawn_into_wind), the scheduled hold (integral action, stiffer tilt loop) stays
    less than half as far from its point (RMS over 0.15 s) as the same hold with the still-air
    settings, which drifts downwind."""
    from taichi_insect.rl.baselines.hold_controller import HoldGains

    def rms_error(wind, gains, steps):
        env = fly_env(6, "steering", push_start_s=[0.25, 0.26], spawn_into_wind=True)
        if wind is not None:
            env = InsectVectorEnv(env.config.replace(simulation={**HALF_BEAT, "wind": wind}))
        hold = HoldController(env, gains)
        env.reset(seed=3)
        actions, sq = [], torch.zeros(env.num_envs, dtype=torch.float64)
        for _ in range(steps):
            actions.append(hold.act())
            env.step(actions[-1])
            sq += ((env.sim.position.double() - env.target_m().double()) ** 2).sum(-1)
        return torch.stack(actions), (sq / steps).sqrt()

    still = [rms_error(None, g, 20)[0] for g in (HoldGains(), HoldGains(wind_advance_ratio=None))]
    assert torch.equal(still[0], still[1])
    wind = {"kind": "uniform", "velocity_m_s": [0.0, -0.5, 0.0]}
    _, scheduled = rms_error(wind, HoldGains(), 65)
    _, unscheduled = rms_error(wind, HoldGains(wind_advance_ratio=None), 65)
    assert scheduled.mean() < 0.5 * unscheduled.mean()
