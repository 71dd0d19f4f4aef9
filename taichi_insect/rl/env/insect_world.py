"""World terms: which insects share a world, and what they touch and see of one another.

`simulation.insects_per_world` = W puts insect n in world n // W (W = 0: all N insects in one world);
insects of different worlds fly through each other unseen. W = 1, the default, is every insect
alone: no insect grid is built and nothing here costs anything. Otherwise `build` gives the env:
- `insect_grid`: the insects' InsectGrid over the scene's bounds (scenes/insect_grid.py), one group
  per world, each insect's bounding radius its body ellipsoid's largest semi-axis, the cell side
  sized for the insects of a world spread over the scene's spawn boxes (so that a swarm just
  spawned has a few per cell; the grid's own floors and caps apply);
- `insect_contacts`: the body contacts between the insects of a world (scenes/insect_contacts.py,
  the obstacle collider's capsule model and margin);
- `insect_neighbours`: the `neighbours` observation's query, when the term is observed.
Every env has `insect_present` (N,) bool: the insects that are in their worlds. With shared worlds
it is the world bookkeeping's `active` itself (worlds.py: an insect whose episode ended leaves the
scene until its world resets), else all True; snapshots keep it; the grid, the contacts and the
neighbours honour it.

The grid is rebuilt after the physics of each step (the insects that diverged, parked at the origin
until their reset, left out) and after every reset (events.run_reset_events, env_state.restore).
"""

from __future__ import annotations

import numpy as np
import torch


def build(env):
    """The env's insect_present, and with shared worlds its insect grid, contacts and neighbours."""
    from taichi_insect.scenes.insect_contacts import InsectContacts, InsectNeighbours
    from taichi_insect.scenes.insect_grid import InsectGrid, default_cell_side_m

    n, cfg = env.num_envs, env.config
    shared = env.worlds  # worlds.py: which insects share a world, and which are in the scene
    env.insect_grid = env.insect_contacts = env.insect_neighbours = env.insect_contact_state = None
    if shared is None:
        env.insect_present = torch.ones(n, dtype=torch.bool, device=env.device)
        return
    env.insect_present = shared.active
    semi = env.collider.semi_axes
    env.insect_contacts = InsectContacts(semi, n, margin_m=env.collider.margin)
    radius = env.insect_contacts.bounding_radius_m.double().cpu()
    groups = shared.world.cpu()
    scene = env.scene
    spawn = scene.spawns if len(scene.spawns) else np.stack([[scene.bounds_min, scene.bounds_max]])
    extent = spawn[:, 1].max(0) - spawn[:, 0].min(0)
    per_world = shared.size
    cell = default_cell_side_m(np.maximum(extent, 1e-3), per_world, float(radius.max()))
    env.insect_grid = InsectGrid(scene.bounds_min, scene.bounds_max, radius, n, groups=groups, cell_m=cell,
                                 device=env.device, dtype=semi.dtype)
    if "neighbours" in env.observation_terms:
        obs = cfg.observation
        env.insect_neighbours = InsectNeighbours(n, k=obs.neighbours, range_m=obs.neighbour_range_m)


def rebuild(env, exclude: torch.Tensor | None = None):
    """List the present insects (less `exclude` (N,) bool) at their positions now."""
    if env.insect_grid is None:
        return
    present = env.insect_present if exclude is None else env.insect_present & ~exclude
    env.insect_grid.rebuild(env.sim.position, present)


def after_physics(env, diverged: torch.Tensor) -> torch.Tensor | None:
    """The step's insect contacts (N,) bool on the env's device (None when every insect is alone),
    after rebuilding the grid at the new positions; the full state in env.insect_contact_state."""
    if env.insect_grid is None:
        return None
    rebuild(env, exclude=diverged)
    state = env.insect_contacts.check(env.sim.state, env.insect_grid, env.insect_present & ~diverged)
    env.insect_contact_state = state
    return state.contact


def neighbour_features(env) -> torch.Tensor:
    """(N, 7 K) float64, the `neighbours` term: the K nearest other present insects of each
    insect's world within R = neighbour_range_m, nearest first, 7 numbers each: relative position
    (body frame) / R, relative velocity (world, in body axes) / the species' top speed (m/s), and
    1; a slot without one (fewer than K within R, the insect alone or absent) reads (1, 0, 0, 0, 0,
    0, 0): R straight ahead, at rest, flag 0."""
    n, k = env.num_envs, env.config.observation.neighbours
    if env.insect_neighbours is None:
        none = torch.zeros(n, k, 7, dtype=torch.float64, device=env.device)
        none[..., 0] = 1.0
        return none.reshape(n, 7 * k)
    f = env.insect_neighbours.query(env.sim.state, env.insect_grid, env.insect_present).features.double()
    scale = torch.ones(n, 1, 7, dtype=torch.float64, device=env.device)
    scale[..., :3] = 1.0 / env.insect_neighbours.range_m
    scale[..., 3:6] = 1.0 / env.stats["v_max"].double().reshape(n, 1, 1)
    return (f * scale).reshape(n, 7 * k)
