"""The `swarm` task: the insects of a world swap sides of the scene through its obstacles.

Each world's K insects (worlds.py; `simulation.insects_per_world`) are split into two teams: the
first ceil(K / 2) start on side A, the scene's (first) spawn box, facing +x; the others on side
B, that box mirrored through the middle of the scene's x bounds, facing -x. Each side holds
S = ceil(K / 2) slots on a lattice across the box (y by z, at the box's middle x, the lattice's
aspect as the box's; a slot is jittered by up to a quarter of the spacing in y and z and anywhere
in the box's x). Team A's insect r starts in A-slot sigma(r) and flies to B-slot tau(r); team B's
insect j starts in B-slot tau(j), where a team-A insect is headed, and flies to A-slot
sigma(rho(j)): every insect ends where another started, and the two teams cross head-on through
the obstacles. sigma, tau, rho are permutations of the S slots drawn per world and episode
(counter-based, from the world's first insect's seed and episode).

The target is the slot itself (absolute, fixed over the episode); success is `reach` with the
`arrival` termination: an insect ends its episode at its target and leaves the scene (worlds.py).
Touching another insect (`insect_collision`) ends it as a failure, as an obstacle does. It sees the
depth image (the other insects of its world included); the `neighbours` observation term is the
config's choice (the swarm presets observe it; an `avoid` policy, which has none, can fly the
task). Slots closer than MIN_SLOT_SPACING_BODY_LENGTHS body lengths are refused (too many insects
for the box).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from taichi_insect.rl.env import hashing
from taichi_insect.rl.env.tasks import ReachTask

SWARM_STREAM = 8
MIN_SLOT_SPACING_BODY_LENGTHS = 4.0


def mirrored_box(box: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(2, 3) the box (2, 3) (min, max corners, world m) mirrored through x = (lo_x + hi_x) / 2."""
    cx = lo[0] + hi[0]
    out = box.copy()
    out[0, 0], out[1, 0] = cx - box[1, 0], cx - box[0, 0]
    return out


def slot_lattice(box: np.ndarray, slots: int) -> tuple[np.ndarray, np.ndarray]:
    """(slot centres (S', 3) world m with S' >= slots, spacing (2,) m in y and z) of a y-by-z
    lattice across the box (2, 3) at its middle x."""
    size = box[1] - box[0]
    sy, sz = max(size[1], 1e-9), max(size[2], 1e-9)
    ny = max(1, math.ceil(math.sqrt(slots * sy / sz)))
    nz = max(1, math.ceil(slots / ny))
    dy, dz = sy / ny, sz / nz
    y = box[0, 1] + dy * (np.arange(ny) + 0.5)
    z = box[0, 2] + dz * (np.arange(nz) + 0.5)
    yy, zz = np.meshgrid(y, z, indexing="ij")
    x = np.full(yy.size, 0.5 * (box[0, 0] + box[1, 0]))
    return np.stack([x, yy.ravel(), zz.ravel()], 1), np.array([dy, dz])


class Swarm(ReachTask):
    """See the module docstring."""

    name, level = "swarm", "expert"
    sees = ("depth",)
    random_yaw, absolute = False, True
    needs_worlds = True
    ends_on = ("arrival", "insect_collision")
    """Refused unless the env's insects share worlds of more than one (worlds.py)."""

    def scene(self, config):
        return "pillars" if config.scene == "empty" else config.scene

    def episode_limit_s(self, base_s, scene, top_speed_m_s):
        box = scene.spawns[0] if len(scene.spawns) else np.stack([scene.bounds_min, scene.bounds_max])
        other = mirrored_box(box, scene.bounds_min, scene.bounds_max)
        span = abs(float(other[:, 0].mean() - box[:, 0].mean()))
        return np.maximum(base_s, 1.5 * span / np.maximum(top_speed_m_s, 1e-6))

    def arrange(self, env, sel: np.ndarray, u: np.ndarray):
        """(start (M, 3) world m, yaw (M,) rad, target (M, 3) world m) of the reset insects sel
        (M,) (whole worlds) with their reset uniforms u (M, >= 8)."""
        scene, k = env.scene, env.worlds.size
        box = scene.spawns[0] if len(scene.spawns) else np.stack([scene.bounds_min, scene.bounds_max])
        sides = (box, mirrored_box(box, scene.bounds_min, scene.bounds_max))
        s = math.ceil(k / 2)
        lattice = [slot_lattice(b, s) for b in sides]
        spacing = float(lattice[0][1].min())
        body = env.body_length[torch.as_tensor(sel, device=env.device)].max().item()
        if spacing < MIN_SLOT_SPACING_BODY_LENGTHS * body:
            raise ValueError(f"task swarm: {k} insects per world give slots {spacing:.3g} m apart in the "
                             f"spawn box of scene {scene.name!r}, under {MIN_SLOT_SPACING_BODY_LENGTHS:g} "
                             f"body lengths ({MIN_SLOT_SPACING_BODY_LENGTHS * body:.3g} m); use fewer "
                             f"insects per world")
        leaders = np.unique(sel - sel % k)
        lead = torch.as_tensor(leaders, device=env.seeds.device)
        n_slots = len(lattice[0][0])
        w = hashing.uniform(env.seeds[lead], env.episode[lead], 3 * n_slots, stream=SWARM_STREAM)
        w = w.cpu().numpy()
        perms = np.argsort(w.reshape(len(leaders), 3, n_slots), axis=-1, kind="stable")
        sigma, tau, rho = perms[:, 0], perms[:, 1], perms[:, 2]
        keep = np.argsort(rho >= s, axis=1, kind="stable")[:, :s]  # rho's entries below s, in order
        rho = np.take_along_axis(rho, keep, 1)  # a permutation of team A's s start slots
        wl, r = np.searchsorted(leaders, sel - sel % k), sel % k
        team_b = r >= s
        j = np.where(team_b, r - s, r)
        side = team_b.astype(int)
        slot = np.where(team_b, tau[wl, j], sigma[wl, j])
        goal_slot = np.where(team_b, sigma[wl, rho[wl, j]], tau[wl, j])
        centres = np.stack([lattice[0][0], lattice[1][0]])  # (2, S', 3) the sides' slot centres
        spacing = np.stack([lattice[0][1], lattice[1][1]])[side]  # (M, 2) m
        x_lo, x_hi = np.array([b[0, 0] for b in sides])[side], np.array([b[1, 0] for b in sides])[side]
        start = centres[side, slot].copy()
        start[:, 0] = x_lo + u[:, 5] * (x_hi - x_lo)
        start[:, 1] += (u[:, 6] - 0.5) * 0.5 * spacing[:, 0]
        start[:, 2] += (u[:, 7] - 0.5) * 0.5 * spacing[:, 1]
        return start, np.where(team_b, math.pi, 0.0), centres[1 - side, goal_slot]

    def offsets(self, d):
        return np.broadcast_to(d.goals[:, None], d.times.shape + (3,)).copy()
