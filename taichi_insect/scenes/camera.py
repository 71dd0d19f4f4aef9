"""`DepthCamera`: the insects' depth images over a scene, written in place into torch tensors.

Usage:

    cam = DepthCamera(scene, n_insects=64, resolution=64, fov_deg=90.0, range_m=5.0,
                      mount_m=[species.body_length_m / 2, 0, 0])
    depth = cam.render(position, quaternion)   # (N, 1, H, W) float32 in [0, 1], in place
    near_ids, near_depth = cam.nearest()        # (N, O) of the last render

position: (N, 3) world centre of mass (m); quaternion: (N, 4) (w, x, y, z) body->world.
Or `cam.render_pose(state)` with a physics state (N, >= 7) whose first columns are
px, py, pz, qw, qx, qy, qz (no copy when it is contiguous). Camera geometry and id
codes: `taichi_insect.kernels.camera`. `accelerated=False` traces every ray against every
obstacle (the reference the grid is tested against).

Other insects: a camera given its insects' body semi-axes (`body_semi_axes_m`, (N, 3) body m,
`physics.species.body_semi_axes_m`) sees them when `render_pose(pose, insects=grid)` is given the
insects' grid (`scenes.insect_grid.InsectGrid` of the same N insects, rebuilt at pose[:, :3] with
their presence): every insect's image shows the body ellipsoids of the other present insects of
its group, with the codes `sdf_layout.insect_id(m)` in `ids` (never obstacle indices: `nearest()`
keeps listing obstacles only).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from taichi_insect import backend
from taichi_insect.kernels import sdf_layout as L
from taichi_insect.scenes.grid import build_grid


class SceneArrays:
    """The scene's obstacle table and grid as torch tensors on the backend's device.

    kinds (max(M, 1),) int32 (a padding row of kind -1 when empty), params
    (max(M, 1), N_PARAMS) backend float, cell_start, cell_items int32, grid_f (6,) float,
    grid_n (3,) int32; m_count = M; ground_z (m).
    """

    def __init__(self, scene, device=None, **grid_options):
        cfg = backend.ensure()
        self.device = device or cfg.torch_device
        self.dtype = cfg.torch_dtype
        self.scene = scene
        self.grid = build_grid(scene.boxes, scene.bounds_min, scene.bounds_max, **grid_options)
        m = scene.n_obstacles
        kinds = scene.kinds if m else np.full(1, -1, np.int32)
        params = scene.params if m else np.zeros((1, L.N_PARAMS))
        t = dict(device=self.device)
        self.m_count = m
        self.kinds = torch.as_tensor(kinds, dtype=torch.int32, **t).contiguous()
        self.params = torch.as_tensor(params, dtype=self.dtype, **t).contiguous()
        self.cell_start = torch.as_tensor(self.grid.cell_start, dtype=torch.int32, **t)
        self.cell_items = torch.as_tensor(self.grid.cell_items, dtype=torch.int32, **t)
        self.grid_f = torch.as_tensor(self.grid.meta, dtype=self.dtype, **t)
        self.grid_n = torch.as_tensor(self.grid.dims, dtype=torch.int32, **t)
        self.ground_z = float(scene.ground_height)

    def args(self, accelerated: bool):
        """The scene arguments of the raymarch kernels, in their order."""
        return (self.kinds, self.params, self.m_count, self.cell_start, self.cell_items, self.grid_f,
                self.grid_n, int(bool(accelerated)), self.ground_z)


def pose_tensor(position, quaternion, dtype, device) -> torch.Tensor:
    """(N, 7) contiguous pose [px, py, pz, qw, qx, qy, qz] from (N, 3) and (N, 4) arrays."""
    p = torch.as_tensor(position, dtype=dtype, device=device).reshape(-1, 3)
    q = torch.as_tensor(quaternion, dtype=dtype, device=device).reshape(-1, 4)
    return torch.cat([p, q], dim=1).contiguous()


FAR_M = 1.0e6
"""Where the box of a group without listed insects is put (world m): beyond every ray's range."""


def group_boxes(grid, position: torch.Tensor) -> torch.Tensor:
    """(G, 6) min xyz, max xyz (world m) of the bounding spheres of each group's insects listed in
    `grid` (an InsectGrid rebuilt at position (N, 3) world m); a point FAR_M away for a group with
    none. On the grid's device, without a host sync (a few O(N) tensor operations)."""
    n_items = grid.cell_items.shape[0]
    valid = (torch.arange(n_items, device=grid.cell_items.device) < grid.cell_start[-1]).to(torch.int32)
    listed = torch.zeros(grid.n, dtype=torch.int32, device=valid.device)
    listed.index_add_(0, grid.cell_items.long(), valid)
    keep = (listed > 0)[:, None]
    r = grid.radius.to(position.dtype)[:, None]
    far = torch.full((grid.n_groups, 3), FAR_M, dtype=position.dtype, device=position.device)
    idx = grid.groups.long()[:, None].expand(grid.n, 3)
    lo = far.scatter_reduce(0, idx, torch.where(keep, position - r, far[:1]), "amin")
    hi = (-far).scatter_reduce(0, idx, torch.where(keep, position + r, -far[:1]), "amax")
    empty = (lo > hi).any(1, keepdim=True)
    return torch.cat([torch.where(empty, far, lo), torch.where(empty, far, hi)], 1).contiguous()


class DepthCamera:
    """Per-insect depth camera over one scene (see the module docstring).

    n_insects: N; resolution: H = W pixels; fov_deg: full field of view of both image
    axes (deg); range_m: far range (depth 1); near_m: rays start this far from the
    camera (m); hit_tolerance_m: sphere-tracing hit distance (m); max_steps: step limit
    per ray; nearest: O, the instances kept per insect; mount_m: (3,) or (N, 3) camera
    position in the body frame (m); accelerated: use the uniform grid; body_semi_axes_m: (3,) or
    (N, 3) the insects' body ellipsoids (body frame, m), needed to see other insects.
    """

    def __init__(self, scene, n_insects: int, resolution: int = 64, fov_deg: float = 90.0,
                 range_m: float = 5.0, near_m: float = 0.0, hit_tolerance_m: float = 1e-4,
                 max_steps: int = 192, nearest: int = 8, mount_m=(0.0, 0.0, 0.0), accelerated: bool = True,
                 scene_arrays: SceneArrays | None = None, body_semi_axes_m=None):
        if not 0.0 < fov_deg < 180.0:
            raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
        if not 0.0 <= near_m < range_m:
            raise ValueError(f"need 0 <= near_m < range_m, got {near_m}, {range_m}")
        if resolution < 1 or nearest < 1 or max_steps < 1:
            raise ValueError("resolution, nearest and max_steps must be >= 1")
        self.arrays = scene_arrays or SceneArrays(scene)
        dev, dt = self.arrays.device, self.arrays.dtype
        self.n = int(n_insects)
        self.resolution = int(resolution)
        self.tan_half = math.tan(math.radians(fov_deg) / 2.0)
        self.range_m, self.near_m = float(range_m), float(near_m)
        self.tol, self.max_steps = float(hit_tolerance_m), int(max_steps)
        self.accelerated = bool(accelerated)
        mount = torch.as_tensor(np.asarray(mount_m, float), dtype=dt, device=dev)
        self.mount = mount.expand(self.n, 3).contiguous() if mount.ndim == 1 else mount.contiguous()
        h = w = self.resolution
        self.depth = torch.ones((self.n, 1, h, w), dtype=torch.float32, device=dev)
        """(N, 1, H, W) float32 normalised depth of the last render (1 = nothing in range)."""
        self.ids = torch.full((self.n, h, w), L.MISS, dtype=torch.int32, device=dev)
        """(N, H, W) int32 instance ids of the last render (obstacle index, GROUND or MISS)."""
        self.near_ids = torch.full((self.n, nearest), L.MISS, dtype=torch.int32, device=dev)
        self.near_depth = torch.ones((self.n, nearest), dtype=torch.float32, device=dev)
        self._all = torch.ones(self.n, dtype=torch.int32, device=dev)
        self.semi_axes = None
        """(N, 3) body ellipsoid semi-axes (body frame, m), or None: other insects cannot be seen."""
        if body_semi_axes_m is not None:
            axes = np.broadcast_to(np.asarray(body_semi_axes_m, float), (self.n, 3))
            if not np.all(np.isfinite(axes)) or np.any(axes <= 0):
                raise ValueError("body_semi_axes_m must be finite and > 0, (3,) or (N, 3)")
            self.semi_axes = torch.as_tensor(axes.copy(), dtype=dt, device=dev)
        # the insect arguments when no insect is seen (not read by the kernel; their dtypes only)
        i32 = dict(dtype=torch.int32, device=dev)
        self._no_insects = (torch.zeros((1, 3), dtype=dt, device=dev), torch.zeros(6, dtype=dt, device=dev),
                            torch.ones(4, **i32), torch.zeros(2, **i32), torch.zeros(1, **i32),
                            torch.zeros(1, **i32), torch.zeros((1, 6), dtype=dt, device=dev), 0)
        self._grid_checked = None

    def render_pose(self, pose: torch.Tensor, out: torch.Tensor | None = None,
                    mask: torch.Tensor | None = None, insects=None) -> torch.Tensor:
        """Render from pose (N, >= 7) [px, py, pz, qw, qx, qy, qz, ...]; returns the depth.
        mask: (N,) bool, render only these insects (the others' images stay as they are);
        insects: an `InsectGrid` of these N insects rebuilt at pose[:, :3] (None: the scene alone),
        to see the other present insects of each one's group (see the module docstring)."""
        from taichi_insect.kernels.camera import render_depth

        if pose.shape[0] != self.n or pose.shape[1] < 7:
            raise ValueError(f"pose must be ({self.n}, >= 7), got {tuple(pose.shape)}")
        depth = self.depth if out is None else out
        active = self._all if mask is None else mask.to(device=self._all.device, dtype=torch.int32)
        seen = self._no_insects if insects is None else self._insect_args(insects, pose)
        render_depth(pose.contiguous(), self.mount, *self.arrays.args(self.accelerated), self.tan_half,
                     self.near_m, self.range_m, self.tol, self.max_steps, active.contiguous(), *seen,
                     depth, self.ids)
        self._last = depth
        return depth

    def _insect_args(self, grid, pose: torch.Tensor) -> tuple:
        """The kernel's insect arguments from an InsectGrid (checked once per grid object) and the
        poses, with the box of each group's listed insects."""
        if self._grid_checked is not grid:
            if self.semi_axes is None:
                raise ValueError("DepthCamera: seeing insects needs body_semi_axes_m")
            if grid.n != self.n:
                raise ValueError(f"DepthCamera: the insect grid holds {grid.n} insects, the camera {self.n}")
            if torch.device(grid.device) != torch.device(self.semi_axes.device):
                raise ValueError(f"DepthCamera: the insect grid is on {grid.device}, "
                                 f"the camera on {self.semi_axes.device}")
            if self.n and bool((grid.radius.to(self.semi_axes.dtype) < self.semi_axes.max(1).values
                                * (1 - 1e-6)).any()):
                raise ValueError("DepthCamera: the insect grid's radius is below a body's largest semi-axis "
                                 "(a body could stick out of the cells listing it)")
            self._grid_checked = grid
            self._grid_f = grid.grid_f.to(self.semi_axes.dtype)  # fixed at the grid's construction
        box = group_boxes(grid, pose[:, :3].to(self.semi_axes.dtype))
        return (self.semi_axes, self._grid_f, grid.grid_n, grid.cell_start, grid.cell_items, grid.groups, box,
                1)

    def render(self, position, quaternion, out: torch.Tensor | None = None) -> torch.Tensor:
        """Render from position (N, 3) world m and quaternion (N, 4); returns the depth."""
        return self.render_pose(pose_tensor(position, quaternion, self.arrays.dtype, self.arrays.device), out)

    def nearest(self):
        """(near_ids (N, O) int32, near_depth (N, O) float32) of the last render, nearest first."""
        from taichi_insect.kernels.camera import nearest_instances

        nearest_instances(getattr(self, "_last", self.depth), self.ids, self.near_ids, self.near_depth)
        return self.near_ids, self.near_depth

    def ray_directions_body(self) -> np.ndarray:
        """(H, W, 3) unit ray directions in the body frame (the kernel's pixel model)."""
        h = w = self.resolution
        sx = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * self.tan_half
        sy = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * self.tan_half
        d = np.stack(np.broadcast_arrays(1.0, -sx[None, :], sy[:, None]), axis=-1)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)
