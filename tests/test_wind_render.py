"""The wind drawn in renders: one insect's field at many points (wind/probe.py) and its arrows."""

import numpy as np
import torch

from taichi_insect.wind import build_wind
from taichi_insect.wind.probe import WindProbe


def test_the_probe_is_the_insects_own_field_anywhere():
    table = {"kind": "turbulence"}
    field = build_wind(table, 3)
    field.redraw(torch.arange(3), torch.tensor([4, 5, 6]), torch.zeros(3, dtype=torch.int64))
    probe = WindProbe(table, field.state_dict(), insect=1)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, size=(7, 3))
    for k in range(7):  # the field of insect 1, evaluated at one point at a time by the field itself
        where = torch.zeros(3, 3, dtype=torch.float64)
        where[1] = torch.as_tensor(pts[k])
        want = field.sample(where, torch.full((3,), 0.3, dtype=torch.float64)).velocity[1].numpy()
        np.testing.assert_allclose(probe.velocity(pts, 0.3)[k], want, rtol=0, atol=1e-12)
    other = WindProbe(table, field.state_dict(), insect=2).velocity(pts, 0.3)
    assert not np.allclose(other, probe.velocity(pts, 0.3))  # each insect's episode drew its own


def test_wind_arrows_are_drawn_and_hidden_behind_surfaces():
    from taichi_insect.render.render import Frame, ViewCamera, draw_wind, wind_lattice

    view = ViewCamera.look_at([0.0, -3.0, 1.0], [0.0, 0.0, 1.0], 160, 90)
    pts = wind_lattice([-0.5, -0.5, 0.8], [0.5, 0.5, 1.2])
    assert pts.shape == (108, 3)
    vel = np.tile([0.5, 0.0, 0.0], (len(pts), 1))
    open_frame = Frame(np.zeros((90, 160, 3), np.uint8), np.full((90, 160), 1e30, np.float32),
                       np.zeros((90, 160), np.int32), np.zeros((90, 160), np.int32))
    assert draw_wind(open_frame, view, pts, vel) == 108 and open_frame.image.any()
    wall = Frame(np.zeros((90, 160, 3), np.uint8), np.full((90, 160), 1.0, np.float32),
                 np.zeros((90, 160), np.int32), np.zeros((90, 160), np.int32))
    assert draw_wind(wall, view, pts, vel) == 0 and not wall.image.any()  # a surface 1 m away hides them
