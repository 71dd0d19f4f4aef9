"""Loader conventions of the WABBIT bumblebee case: rotation order, rates, left/right mirror."""

import numpy as np
import pytest

from taichi_insect.aero_fit import dataset, prescribed


@pytest.fixture(scope="module")
def case(cfd_dir):
    return dataset.load_wabbit_case(cfd_dir, n_elements=12)


def _passive(axis, a):
    """Independent elementary passive rotations, written out per WABBIT's definitions."""
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(np.shape(a) + (3, 3))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    k = 3 - i - j
    m[..., k, k] = 1.0
    m[..., i, i], m[..., j, j], m[..., i, j], m[..., j, i] = c, c, s, -s
    return m


def test_tip_path_matches_wabbit_rotation_order(case, cfd_dir):
    kin = np.loadtxt(cfd_dir / "kinematics.t", comments="%")
    eta = kin[:, 7]
    tip = np.array([0.0, 0.9, 0.0])
    for side, (a, p, th) in ((0, kin[:, 8:11].T), (1, kin[:, 11:14].T)):
        if side == 0:  # body->wing = Ry(alpha) Rz(theta) Rx(phi) Ry(eta)
            m = _passive("y", a) @ _passive("z", th) @ _passive("x", p) @ _passive("y", eta)
        else:  # Ry(-alpha) Rz(theta) Rx(-phi) Rx(pi) Ry(eta)
            m = (_passive("y", -a) @ _passive("z", th) @ _passive("x", -p)
                 @ _passive("x", np.full_like(eta, np.pi)) @ _passive("y", eta))
        hinge = np.array([0.3, 0.23 * (1 - 2 * side), 0.23])
        expect = hinge + np.einsum("nji,j->ni", m, tip)
        got = prescribed.tip_path(case, side, tip)
        assert np.allclose(got, expect, atol=1e-12)
    # the stroke reaches its dorsal extreme (phi max) at t = 1, tip toward the back and up
    i = np.argmin(np.abs(case.t - 1.0))
    left = prescribed.tip_path(case, 0, tip)[i]
    assert left[1] > 0.2 and left[0] < 0.3


def test_rates_match_recorded_wing_angular_velocity(case):
    for w, rec in zip(case.wings, case.meta["recorded_omega"]):
        m, om, _ = prescribed.wing_pose(w.angles, w.rates, w.accs, case.eta, w.side)
        om_wing = np.einsum("nij,nj->ni", m, om)
        sl = slice(100, -100)
        assert np.abs(om_wing[sl] - rec[sl]).max() < 1e-3 * np.abs(rec).max()


def test_left_right_mirror_for_symmetric_kinematics(case):
    mirror = np.diag([1.0, -1.0, 1.0])
    assert np.array_equal(case.wings[0].angles, case.wings[1].angles)  # the recorded case is symmetric
    tip_l, tip_r = prescribed.tip_path(case, 0), prescribed.tip_path(case, 1)
    assert np.allclose(tip_r, tip_l @ mirror, atol=1e-12)
    # forces: body-frame basis mirrored in y (the wind is along the symmetry plane)
    u_b = np.einsum("nij,j->ni", case.body_matrix, case.wind)
    fl = prescribed.wing_basis(*prescribed.wing_pose(*_kin(case, 0)), case.wings[0].hinge, u_b,
                               case.elements, 1.0)[0]
    fr = prescribed.wing_basis(*prescribed.wing_pose(*_kin(case, 1)), case.wings[1].hinge, u_b,
                               case.elements, 1.0)[0]
    assert np.allclose(fr, fl @ mirror, atol=1e-9 * np.abs(fl).max())
    # the CFD's own wing forces are mirror images too (global frame: the mirror is y_body)
    body_l = np.einsum("nij,nj->ni", case.body_matrix, case.wings[0].force)
    body_r = np.einsum("nij,nj->ni", case.body_matrix, case.wings[1].force)
    sl = case.window("train") | case.window("test")
    assert np.abs(body_r[sl] - body_l[sl] @ mirror).max() < 0.05 * np.abs(body_l[sl]).max()


def _kin(case, i):
    w = case.wings[i]
    return w.angles, w.rates, w.accs, case.eta, w.side


def test_planform_and_setup_read_from_the_case_files(case):
    el = case.elements
    area = float((el.chord * el.dr).sum())
    assert 0.29 < area < 0.31  # R = 1, Fourier outline of bumblebee_wing_shape.ini
    # WABBIT's outline convention (radius evaluated at theta + pi): the wing reaches the tip
    # at exactly R = 1 from a root at 0.053 R, and its nearly straight leading edge lies
    # just ahead of the feathering axis (x = 0) along the whole span
    pf = case.meta["planform"]
    assert pf.tip == pytest.approx(1.0, abs=1e-3) and pf.root == pytest.approx(0.053, abs=2e-3)
    assert np.all(el.x_le > 0.0) and el.x_le.max() < 0.14
    assert np.all(el.x_le - el.chord < 0.0) and np.median(el.x_mid) < 0.0
    assert np.allclose(case.wind, [1.246, 0, 0])
    assert np.allclose(case.wings[1].hinge, [0.3, -0.23, 0.23])
    nose = case.body_matrix[0, 0]  # body x in global coordinates: forward (-x global) and up
    assert nose[0] < 0 and nose[2] == pytest.approx(np.sin(np.radians(24.5)), abs=1e-6)
