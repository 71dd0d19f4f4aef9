"""`SceneCollider`: per-insect contact with the scene's obstacles and ground, each step.

    col = SceneCollider(scene, semi_axes_m=[L / 2, W / 2, D / 2], n_insects=N)
    c = col.check(position, quaternion)      # or col.check_pose(state (N, >= 7))
    c.contact (N,) bool, c.penetration_m (N,), c.clearance_m (N,), c.nearest_id (N,),
    c.out_of_bounds (N,) bool

The body model (ellipsoid against the ground, bounding capsule against obstacles) is
described in `taichi_insect.kernels.scene_collision`. Tensors live on the backend device;
the outputs are reused between calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from taichi_insect.scenes.camera import SceneArrays, pose_tensor


@dataclass
class Contacts:
    """Per-insect contact state (torch tensors, N rows).

    contact: bool, overlapping the ground or an obstacle (clearance < 0); penetration_m:
    depth of the deepest overlap (m, >= 0); clearance_m: signed gap to the nearest
    surface (m), exact up to the collider's margin_m and clipped to it; nearest_id:
    int32 obstacle index, GROUND (-2) or MISS (-1, nothing within margin_m);
    out_of_bounds: bool, centre of mass outside the scene bounds.
    """

    contact: torch.Tensor
    penetration_m: torch.Tensor
    clearance_m: torch.Tensor
    nearest_id: torch.Tensor
    out_of_bounds: torch.Tensor


class SceneCollider:
    """Contact queries of N ellipsoidal bodies (semi_axes_m (3,) or (N, 3), body frame, m).

    margin_m: clearance query distance; accelerated: use the uniform grid (else all
    obstacles are tested, the reference).
    """

    def __init__(self, scene, semi_axes_m, n_insects: int, margin_m: float = 0.05,
                 accelerated: bool = True, scene_arrays: SceneArrays | None = None):
        self.arrays = scene_arrays or SceneArrays(scene)
        dev, dt = self.arrays.device, self.arrays.dtype
        self.n = int(n_insects)
        axes = torch.as_tensor(np.asarray(semi_axes_m, float), dtype=dt, device=dev)
        self.semi_axes = axes.expand(self.n, 3).contiguous() if axes.ndim == 1 else axes.contiguous()
        self.margin = float(margin_m)
        self.accelerated = bool(accelerated)
        self.lo = torch.as_tensor(scene.bounds_min, dtype=dt, device=dev)
        self.hi = torch.as_tensor(scene.bounds_max, dtype=dt, device=dev)
        self._contact = torch.zeros(self.n, dtype=torch.int32, device=dev)
        self._pen = torch.zeros(self.n, dtype=dt, device=dev)
        self._clear = torch.zeros(self.n, dtype=dt, device=dev)
        self._id = torch.zeros(self.n, dtype=torch.int32, device=dev)

    def check_pose(self, pose: torch.Tensor) -> Contacts:
        """Contacts for pose (N, >= 7) [px, py, pz, qw, qx, qy, qz, ...] (world m)."""
        from taichi_insect.kernels.scene_collision import collide_bodies

        pose = pose.contiguous()
        collide_bodies(pose, self.semi_axes, *self.arrays.args(self.accelerated), self.margin,
                       self._contact, self._pen, self._clear, self._id)
        p = pose[:, :3].to(self.lo.dtype)
        out = ((p < self.lo) | (p > self.hi)).any(dim=1)
        return Contacts(self._contact.bool(), self._pen, self._clear, self._id, out)

    def check(self, position, quaternion) -> Contacts:
        """Contacts for position (N, 3) world m and quaternion (N, 4) (w, x, y, z)."""
        return self.check_pose(pose_tensor(position, quaternion, self.arrays.dtype, self.arrays.device))
