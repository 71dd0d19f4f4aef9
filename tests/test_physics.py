"""Simulator physics: reference agreement, invariants, symmetry, convergence, batching, for both
dynamics: "coupled" (flight dynamics v2, the default) and "rigid" (the first milestone's step,
which the v1 policies fly). The coupled dynamics' own invariants are in test_dynamics.py."""

import numpy as np
import pytest
import torch

from taichi_insect.kernels import layout as L
from taichi_insect.physics.frames import quat_to_matrix


def make(ti64, names, ids, **kw):
    from taichi_insect.physics.simulator import Simulator

    return Simulator(names, ids, **kw)


def reference_scale(want):
    """Per-column scale of a reference array; the interval-mean powers (a small difference of
    large instantaneous ones, the inertial power above all) share the powers' largest value."""
    scale = np.abs(want).max(0) + 1e-300
    if want.shape[-1] == L.N_DIAG:
        scale[L.P_AERO:L.P_POSITIVE + 1] = np.abs(want[:, L.P_AERO:L.P_POSITIVE + 1]).max() + 1e-300
    return scale


def assert_step_matches_reference(sim, rtol=1e-9):
    """One control interval of `sim` against its float64 NumPy reference, every column within
    rtol of its scale (`reference_scale`)."""
    ref = sim.reference_step()
    sim.advance()
    for got, want in zip(sim.numpy_state(), ref):
        scale = reference_scale(want)
        assert np.all(np.abs(got - want) <= rtol * scale + 1e-300), np.abs(got - want).max()


def stir(sim, seed=0):
    """Random but reproducible initial motion and commands."""
    g = np.random.default_rng(seed)
    n = sim.n
    sim.reset(velocity=g.normal(0, 0.3, (n, 3)), phase=g.uniform(0, 1, n),
              roll=g.normal(0, 0.2, n), yaw=g.uniform(-3, 3, n))
    sim.state[:, L.WX:L.WZ + 1] = torch.as_tensor(g.normal(0, 2.0, (n, 3)), dtype=sim.dtype)
    amp, freq = sim.trim_command()
    sim.set_commands(amp * torch.as_tensor(g.uniform(0.8, 1.2, (n, 2)), dtype=sim.dtype),
                     freq * torch.as_tensor(g.uniform(0.9, 1.1, (n, 2)), dtype=sim.dtype),
                     torch.as_tensor(g.uniform(-0.3, 0.3, (n, 2)), dtype=sim.dtype))


DYNAMICS = ["coupled", "rigid"]
# the body's inertia columns each step reads
INERTIA = {"coupled": [L.IBXX, L.IBYY, L.IBZZ], "rigid": [L.IXX, L.IYY, L.IZZ]}


@pytest.mark.parametrize("dynamics", DYNAMICS)
@pytest.mark.parametrize("model", ["full", "qs", "qs_am"])
@pytest.mark.parametrize("kinematics", ["fourier", "cosine"])
def test_taichi_f64_matches_numpy_reference(ti64, model, kinematics, dynamics):
    sim = make(ti64, ["hoverfly", "morpho", "bumblebee"], [0, 1, 2, 0, 2], model=model,
               kinematics=kinematics, wind=(0.3, -0.1, 0.05), dynamics=dynamics)
    stir(sim)
    sim.free[3] = 0
    assert_step_matches_reference(sim)


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_mid_beat_latches_match_numpy_reference(ti64, dynamics):
    """latches_per_wingbeat per species (1, 2, 2) over 1.3 wingbeats: the Taichi step and the
    float64 reference agree, and the two-latch species took their commands at mid-beat."""
    sim = make(ti64, ["hoverfly", "morpho", "bumblebee"], [0, 1, 2, 1], control_wingbeats=1.3,
               latches_per_wingbeat=[1, 2, 2], dynamics=dynamics)
    from taichi_insect.physics.kinematics import AMP_CMD, AMP_TO, PHASE

    stir(sim, seed=3)
    sim.wingbeat[:, :, PHASE] = torch.tensor([0.1, 0.1, 0.1, 0.6], dtype=sim.dtype)[:, None]
    ref = sim.reference_step()
    sim.advance()
    for got, want in zip(sim.numpy_state(), ref):
        scale = reference_scale(want)
        assert np.all(np.abs(got - want) <= 1e-9 * scale + 1e-300), np.abs(got - want).max()

    wb = sim.wingbeat.double()
    assert (wb[:, :, AMP_TO] == wb[:, :, AMP_CMD]).all()  # every insect crossed a latch
    # one latch per beat: the hoverfly (from 0.1) crossed phase 1 only; the two-latch insects
    # at 0.1 crossed 0.5 and 1.0, the one at 0.6 crossed 1.0 and 1.5
    assert float(wb[0, 0, PHASE]) > 1.0 and float(wb[3, 0, PHASE]) > 1.5


def test_float32_agrees_with_float64_within_stated_tolerance(ti64):
    """f32 on the CPU: positions after one wingbeat within 1e-4 of the motion (stated)."""
    from taichi_insect import backend

    out = {}
    for prec in ("f32", "f64"):
        backend.ensure(precision=prec, arch="cpu")
        sim = make(ti64, ["hoverfly"], [0, 0])
        stir(sim)
        p0 = sim.position.double().clone()
        sim.advance()
        out[prec] = (sim.position.double() - p0).numpy(), sim.numpy_state()[0]
    backend.ensure(precision="f64", arch="cpu")
    moved = np.abs(out["f64"][0]).max()
    assert np.abs(out["f32"][0] - out["f64"][0]).max() < 1e-4 * moved + 1e-9
    q32, q64 = out["f32"][1][:, 3:7], out["f64"][1][:, 3:7]
    assert np.abs(q32 - q64).max() < 1e-4


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_free_fall(ti64, dynamics):
    sim = make(ti64, ["hoverfly"], [0], wings=False, dynamics=dynamics)
    sim.reset(position=[[0.0, 0.0, 2.0]], velocity=[[0.1, 0.0, 0.0]])
    t = 0.0
    for _ in range(20):
        sim.advance()
        t += float(sim.control_period[0])
    z = float(sim.position[0, 2])
    assert z == pytest.approx(2.0 - 9.80665 * t**2 / 2, rel=1e-12)
    assert float(sim.position[0, 0]) == pytest.approx(0.1 * t, rel=1e-12)


def angular_momentum_and_energy(sim):
    st = sim.numpy_state()[0]
    inertia = sim.tables["body"][0, INERTIA[sim.dynamics]].numpy()
    w = st[:, L.WX:L.WZ + 1]
    rot = quat_to_matrix(st[:, L.QW:L.QZ + 1])
    lw = np.einsum("nij,nj->ni", rot, inertia * w)
    return lw[0], 0.5 * np.sum(inertia * w * w)


@pytest.mark.parametrize("dynamics, tol", [("rigid", 1e-6), ("coupled", 1e-4)])
def test_torque_free_rotation_conserves_momentum_and_energy(ti64, dynamics, tol):
    """Asymmetric body (I = 1, 2, 3 x 1e-9), tumbling: 10^4 steps (RK4 in the rigid step;
    second order in the coupled one, hence its looser bound)."""
    sim = make(ti64, ["hoverfly"], [0], wings=False, gravity=0.0, dynamics=dynamics,
               substeps_per_wingbeat=32)  # the step set here, not the species' own setting
    sim.tables["body"][0, INERTIA[dynamics]] = torch.tensor([1e-9, 2e-9, 3e-9], dtype=sim.dtype)
    sim.reset()
    sim.state[0, L.WX:L.WZ + 1] = torch.tensor([30.0, 5.0, 20.0], dtype=sim.dtype)  # rad/s
    l0, e0 = angular_momentum_and_energy(sim)
    steps = int(sim.table.steps(0))
    for _ in range(10_000 // steps + 1):
        sim.advance()
    l1, e1 = angular_momentum_and_energy(sim)
    dt = sim.table.dt(0)
    assert (10_000 // steps + 1) * steps >= 10_000 and dt * 30 < 0.01  # well resolved
    assert np.abs(l1 - l0).max() / np.linalg.norm(l0) < tol
    assert abs(e1 - e0) / e0 < tol
    q = sim.quaternion[0].numpy()
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_constant_torque_about_a_principal_axis(ti64, dynamics):
    sim = make(ti64, ["hoverfly"], [0], wings=False, gravity=0.0, dynamics=dynamics)
    iyy = float(sim.tables["body"][0, INERTIA[dynamics][1]])
    sim.external[0, 4] = 1e-9  # N m about body y
    t = 0.0
    for _ in range(5):
        sim.advance()
        t += float(sim.control_period[0])
    w = sim.angular_velocity[0].numpy()
    assert w[1] == pytest.approx(1e-9 * t / iyy, rel=1e-12)
    assert abs(w[0]) < 1e-12 and abs(w[2]) < 1e-12


@pytest.mark.parametrize("name", ["hoverfly", "morpho"])
def test_mirrored_wings_give_no_side_force_roll_or_yaw(ti64, name):
    sim = make(ti64, [name], [0], control_wingbeats=0.37)
    sim.reset(tethered=[True])
    for _ in range(4):
        sim.advance()
        f, tq = sim.diag[0, L.FX:L.FZ + 1].numpy(), sim.diag[0, L.TX:L.TZ + 1].numpy()
        scale = np.abs(f).max()
        assert abs(f[1]) < 1e-12 * scale
        assert abs(tq[0]) < 1e-12 * scale * 0.01 and abs(tq[2]) < 1e-12 * scale * 0.01


def test_halving_dt_changes_one_wingbeat_by_little(ti64):
    """Rigid step: 32 -> 64 -> 128 substeps; differences shrink (first order; the coupled
    step's second order is shown in test_dynamics.py)."""
    ends = []
    for subs in (32, 64, 128):
        sim = make(ti64, ["hoverfly"], [0], substeps_per_wingbeat=subs, dynamics="rigid")
        stir(sim, seed=4)
        p0 = sim.position.clone()
        sim.advance()
        ends.append(((sim.position - p0).numpy()[0], sim.numpy_state()[0][0, 3:13]))
    d1 = np.abs(ends[1][0] - ends[0][0]).max()
    d2 = np.abs(ends[2][0] - ends[1][0]).max()
    moved = np.abs(ends[2][0]).max()
    assert d2 < 0.7 * d1  # converging
    assert d2 < 0.02 * moved  # stated bound: 2 % of the displacement over one wingbeat


def test_batch_independence(ti64):
    small = make(ti64, ["hoverfly", "morpho"], [0])
    stir(small, seed=7)
    big = make(ti64, ["hoverfly", "morpho"], np.r_[0, np.random.default_rng(1).integers(0, 2, 4095)])
    stir(big, seed=8)
    big.state[0] = small.state[0]
    big.wingbeat[0] = small.wingbeat[0]
    for _ in range(2):
        small.advance()
        big.advance()
    assert torch.equal(small.state[0], big.state[0])
    assert torch.equal(small.diag[0], big.diag[0])


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_strided_outer_loop_steps_every_insect_as_the_plain_loop(ti64, dynamics):
    """The kernels' outer loop runs over insects x stride slots so that Taichi's CPU threads
    share a small batch (backend.CPU_MIN_BLOCK); every insect must still be stepped once, with
    the same arithmetic: bit for bit the plain loop's (stride 1), at an awkward batch size."""
    ids = np.random.default_rng(2).integers(0, 2, 37)
    strided, plain = (make(ti64, ["hoverfly", "morpho"], ids, dynamics=dynamics) for _ in range(2))
    strided.loop_stride = 29  # 37 x 29 = 1073 slots: more than one block of 512, a ragged last one
    plain.loop_stride = 1
    for sim in (strided, plain):
        stir(sim, seed=5)
        for _ in range(2):
            sim.advance()
    assert torch.equal(strided.state, plain.state)
    assert torch.equal(strided.diag, plain.diag)
    assert torch.equal(strided.wingbeat, plain.wingbeat)


def test_loop_stride_gives_every_thread_a_block():
    from taichi_insect.backend import CPU_MIN_BLOCK, BackendConfig

    cpu = BackendConfig("cpu", "f32", 2, 0, "")
    for n in (1, 7, 64, 128, 500, 1023):
        assert n * cpu.loop_stride(n) >= 2 * CPU_MIN_BLOCK  # the second thread gets a block
        assert n * (cpu.loop_stride(n) - 1) < 2 * CPU_MIN_BLOCK  # and no more slots than that takes
    assert cpu.loop_stride(1024) == 1 and cpu.loop_stride(5000) == 1
    assert BackendConfig("cuda", "f32", 2, 0, "").loop_stride(64) == 1  # the GPU runs every slot
    assert BackendConfig("cpu", "f32", 1, 0, "").loop_stride(64) == 1


def test_torque_jacobian_matches_finite_differences():
    from taichi_insect.physics import kinematics as K
    from taichi_insect.physics import reference
    from taichi_insect.physics.species import load_species
    from taichi_insect.physics.species_table import SpeciesTable

    tb = SpeciesTable.build([load_species("morpho"), load_species("hoverfly")])
    sid = np.array([0, 1])
    wb = np.stack([K.initial_side_state(p, tb.amp_b(s), tb.species[s].baseline_frequency_hz)
                   for s, p in zip(sid, (0.2, 0.6))])
    prof = K.command_profile(wb, tb.body[sid, L.TAU], tb.body[sid, L.GAMMA])
    w0 = np.array([[1.0, -2.0, 0.5], [3.0, 1.0, -1.0]])
    u = np.array([[0.3, 0.1, -0.2]] * 2)
    for side in (0, 1):
        _, _, jac = reference.wing_loads(tb, sid, 0, side, prof, wb[:, K.PHASE], w0, u, 0, 0)
        fd = np.zeros_like(jac)
        for c in range(3):
            dw = np.eye(3)[c] * 1e-6
            tp = reference.wing_loads(tb, sid, 0, side, prof, wb[:, K.PHASE], w0 + dw, u, 0, 0)[1]
            tm = reference.wing_loads(tb, sid, 0, side, prof, wb[:, K.PHASE], w0 - dw, u, 0, 0)[1]
            fd[:, :, c] = (tp - tm) / 2e-6
        assert np.abs(jac - fd).max() < 1e-6 * np.abs(fd).max()


@pytest.mark.parametrize("dynamics", DYNAMICS)
def test_light_body_with_large_wings_stays_finite_at_coarse_steps(ti64, dynamics):
    """The Morpho's rotational damping time (about 0.4 ms) is far below dt = 4.8 ms here."""
    sim = make(ti64, ["morpho"], [0], substeps_per_wingbeat=32, dynamics=dynamics)
    stir(sim, seed=2)
    for _ in range(10):
        sim.advance()
    st = sim.numpy_state()[0]
    assert np.isfinite(st).all() and np.abs(st[:, L.WX:L.WZ + 1]).max() < 1e3


def test_torque_is_the_sum_of_r_cross_f(ti64):
    """One blade element per wing, quasi-steady forces rebuilt outside the simulator."""
    from taichi_insect.physics import frames, kinematics
    from taichi_insect.physics.reference import combine_terms, element_force_terms
    from taichi_insect.render.poses import wing_matrix

    sim = make(ti64, ["hoverfly"], [0], model="qs", blade_elements=1, control_wingbeats=1 / 32)
    sim.reset(tethered=[True], phase=[0.37], pitch=[0.0])
    sim.advance()
    sp = sim.species[0]
    wp = sp.wing_pairs[0]
    el = wp.planform.blade_elements(1)
    coeffs = np.stack([wp.stroke.padded(), wp.deviation.padded(), wp.rotation.padded()])
    a = np.asarray
    ang, rate, acc = kinematics.wing_angles(coeffs, a(sp.amplitude_scaled), a(sp.baseline_amplitude_rad),
                                            a(sp.baseline_amplitude_rad), a(0.0), a(0.0), a(0.37),
                                            a(sp.baseline_frequency_hz), a(0.0))
    force = np.zeros(3)
    torque = np.zeros(3)
    for side in (0, 1):
        m = wing_matrix(*ang, wp.stroke_plane_rad, right=bool(side))
        omega, _ = frames.wing_angular_motion(ang, rate, acc, wp.stroke_plane_rad, side)
        hinge = wp.hinge_left_m * np.array([1, 1 - 2 * side, 1])
        lever = el.x_mid[0] * m[0] + el.r[0] * m[1]
        v = np.cross(omega, lever)
        terms = element_force_terms(v, np.zeros(1), np.zeros(1), m[0], m[2], el.chord[0], el.dr[0], 1.225)
        f = combine_terms(terms, sp.C_Pa, sp.C_D0, sp.C_r, 0)
        force += f
        torque += np.cross(hinge + lever, f)
    diag = sim.numpy_state()[2][0]
    assert np.allclose(diag[L.FX:L.FZ + 1], force, rtol=1e-9, atol=1e-15)  # body = world at zero pitch
    assert np.allclose(diag[L.TX:L.TZ + 1], torque, rtol=1e-9, atol=1e-18)
