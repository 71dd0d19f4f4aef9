"""Physics-driven flight for the renderer: a `Trajectory` recorded from the simulator.

`simulated_flight` flies N insects of one species with the batched simulator, one
control interval per video frame, and records the body poses and the body->wing matrix
of every wing (from the simulator's own wingbeat state, so the drawn wings are the
simulated ones). Commands come from `policy(sim, frame) -> (amplitude (N, 2) rad,
frequency (N, 2) Hz)` or, by default, the species' open-loop trim (baseline amplitude,
the tethered trim frequency). Insects that touch the scene stop (they are frozen there).
"""

from __future__ import annotations

import numpy as np
import torch

from taichi_insect.physics.simulator import Simulator
from taichi_insect.physics.wing_poses import wing_motion
from taichi_insect.progress import close, progress_bar
from taichi_insect.render.poses import MAX_WINGS, InsectShapes, Trajectory


def wing_matrices(sim: Simulator, wingbeat=None, rows=None) -> np.ndarray:
    """(N, MAX_WINGS, 3, 3) body->wing matrices at the simulator's current wingbeat state, or at
    `wingbeat` (N, 2, 10), a state of the same layout (for example one recorded earlier). rows
    (M,) insect indices: the matrices of states of those insects only, `wingbeat` then (M, 2, 10)
    (an insect may repeat: one row per recorded frame)."""
    wb = (sim.wingbeat if wingbeat is None else torch.as_tensor(wingbeat)).detach().cpu().double().numpy()
    table = sim.table
    sid = sim.species_id.cpu().numpy()
    if rows is not None:
        sid = sid[np.asarray(rows)]
    body = table.body[sid]
    out = np.tile(np.eye(3), (len(sid), MAX_WINGS, 1, 1))
    from taichi_insect.kernels import layout as L

    for side in (0, 1):
        for p in range(int(body[:, L.N_PAIRS].max())):
            m = wing_motion(table, sid, p, side, wb[:, side], sim.variant)[0]
            has = p < body[:, L.N_PAIRS]
            out[:, 2 * p + side] = np.where(has[:, None, None], m, out[:, 2 * p + side])
    return out


def simulated_flight(scene, species, n: int, seconds: float, fps: float, seed: int = 0, policy=None,
                     model: str = "full", progress: bool = False, wind: dict | None = None):
    """(InsectShapes, Trajectory, info) of n insects flown by the simulator in `scene`;
    progress: a bar over the frames flown (progress.py); wind: a wind table (docs/wind.md) the
    insects fly in, insect i's draw keyed by (seed + i, episode 0); info["wind_field"] is then the
    field (None in still air)."""
    from taichi_insect.physics.plausibility import trim_frequency
    from taichi_insect.scenes.collision import SceneCollider

    rng = np.random.default_rng(seed)
    shapes = InsectShapes.from_species(species, n)
    beats_per_frame = species.baseline_frequency_hz / fps
    sim = Simulator([species], np.zeros(n, int), model=model, control_wingbeats=beats_per_frame)
    start = scene.sample_spawn(n, rng)
    goal = scene.goals[0, :3] if len(scene.goals) else start + np.array([1.0, 0.0, 0.0])
    yaw = np.arctan2(goal[..., 1] - start[:, 1], goal[..., 0] - start[:, 0])
    trim_f = float(np.clip(trim_frequency(species, model)[0], *species.frequency_range_hz))
    sim.reset(position=start, yaw=yaw, phase=rng.uniform(0, 1, n),
              frequency=torch.full((n, 2), trim_f, dtype=sim.dtype))
    collider = SceneCollider(scene, shapes.semi_axes_m, n, margin_m=0.0)
    field = None
    if wind is not None:
        from taichi_insect.wind import build_wind

        field = build_wind(wind, n)
        field.redraw(torch.arange(n), torch.arange(n) + int(seed), torch.zeros(n, dtype=torch.int64))
    count = max(int(round(seconds * fps)), 1)
    pos = np.zeros((count, n, 3))
    quat = np.zeros((count, n, 4))
    wings = np.zeros((count, n, MAX_WINGS, 3, 3))
    contact = np.zeros((count, n), bool)
    stopped = np.zeros(n, bool)
    bar = progress_bar(count, "fly", enabled=progress, unit="frame")
    for k in range(count):
        pos[k] = sim.position.detach().cpu().double().numpy()
        quat[k] = sim.quaternion.detach().cpu().double().numpy()
        wings[k] = wing_matrices(sim)
        hit = collider.check_pose(sim.state).contact.cpu().numpy() | ~np.isfinite(pos[k]).all(1)
        stopped |= hit
        contact[k] = stopped
        if k > 0:
            pos[k][stopped] = pos[k - 1][stopped]
            quat[k][stopped] = quat[k - 1][stopped]
            wings[k][stopped] = wings[k - 1][stopped]
        if policy is not None:
            sim.set_commands(*policy(sim, k))
        if field is not None and field.nonzero:
            where = sim.position.detach().double().cpu()
            lost = ~torch.isfinite(where).all(1)  # a diverged insect (stopped): still air, not NaN
            air = field.sample(torch.nan_to_num(where), sim.time.detach().double().cpu())
            for a in (air.velocity, air.gradient, air.rate):
                a[lost] = 0.0
            sim.set_air(air.velocity, air.gradient, air.rate)
        sim.advance()
        if bar is not None:
            bar.update(1)
    close(bar)
    info = {"trim_frequency_hz": trim_f, "stopped": int(stopped.sum()),
            "flight": "simulated, open-loop at trim" if policy is None else "simulated, policy",
            "wind_field": field}
    return shapes, Trajectory(np.arange(count) / fps, pos, quat, wings, contact), info
