"""Headless images: third-person frames (PNG), an MP4 video, and insect-eye depth mosaics.

    r = Renderer(scene, shapes, width=640, height=360)
    view = ViewCamera.look_at(eye, target, fov_deg=50)
    frame = r.render(view, trajectory.pose(k), trajectory.wing_rotation[k])
    frame.image   # (H, W, 3) uint8 BGR, ready for cv2.imwrite

`render_trajectory` writes a whole `Trajectory` (frames, video, trails, final mosaic).
Trails are drawn after the kernel, as polylines through the projected past positions,
kept only where a segment's ends are in front of the surface the kernel saw there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from taichi_insect.atomic import save_image
from taichi_insect.kernels import sdf_layout as L
from taichi_insect.progress import progress_bar
from taichi_insect.scenes.camera import SceneArrays


@dataclass(frozen=True)
class ViewCamera:
    """Pinhole third-person camera: eye (3,) world m; right, up, forward (3,) unit axes;
    fov_deg: vertical field of view; width, height: pixels."""

    eye: np.ndarray
    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    fov_deg: float
    width: int
    height: int

    @classmethod
    def look_at(cls, eye, target, width: int, height: int, fov_deg: float = 50.0, up=(0.0, 0.0, 1.0)):
        eye = np.asarray(eye, float)
        f = np.asarray(target, float) - eye
        f /= np.linalg.norm(f)
        r = np.cross(f, np.asarray(up, float))
        if np.linalg.norm(r) < 1e-9:
            r = np.cross(f, [0.0, 1.0, 0.0])
        r /= np.linalg.norm(r)
        return cls(eye, r, np.cross(r, f), f, float(fov_deg), int(width), int(height))

    @property
    def tan_half(self) -> float:
        return math.tan(math.radians(self.fov_deg) / 2)

    def vector(self) -> np.ndarray:
        """(12,) eye, right, up, forward: the kernel's `cam` argument."""
        return np.concatenate([self.eye, self.right, self.up, self.forward])

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (P, 2) as (column, row) and ray distances (P,) of world points (P, 3);
        points behind the camera get NaN pixels."""
        v = np.asarray(points, float).reshape(-1, 3) - self.eye
        z = v @ self.forward
        with np.errstate(divide="ignore", invalid="ignore"):
            sx = (v @ self.right) / (z * self.tan_half * self.width / self.height)
            sy = (v @ self.up) / (z * self.tan_half)
        px = np.stack([(sx + 1) / 2 * self.width - 0.5, (1 - sy) / 2 * self.height - 0.5], axis=1)
        px[z <= 0] = np.nan
        return px, np.linalg.norm(v, axis=1)


@dataclass
class Frame:
    """One rendered frame: image (H, W, 3) uint8 BGR; zbuf (H, W) float32 ray distance (m,
    1e30 for sky); pix_class (H, W) int32 PIX_* codes; pix_index (H, W) int32 obstacle or
    insect index (-1 otherwise)."""

    image: np.ndarray
    zbuf: np.ndarray
    pix_class: np.ndarray
    pix_index: np.ndarray


class Renderer:
    """Third-person renderer of one scene and a fixed set of insects (`InsectShapes`).

    insect_scale: draw insects this many times their size (1 = true size);
    range_m: farthest obstacle drawn; light: direction toward the sun (normalised here).
    """

    def __init__(self, scene, shapes, width: int = 640, height: int = 360, insect_scale: float = 1.0,
                 range_m: float = 40.0, light=(0.4, -0.3, 0.85), accelerated: bool = True,
                 hit_tolerance_m: float = 1e-4, max_steps: int = 256,
                 scene_arrays: SceneArrays | None = None, insect_tiles: bool = True):
        self.arrays = scene_arrays or SceneArrays(scene)
        self.width, self.height = int(width), int(height)
        self.scale, self.range_m = float(insect_scale), float(range_m)
        self.accelerated, self.tol, self.max_steps = bool(accelerated), float(hit_tolerance_m), int(max_steps)
        dt, dev = self.arrays.dtype, self.arrays.device
        as_t = lambda a: torch.as_tensor(np.asarray(a, float), dtype=dt, device=dev).contiguous()  # noqa: E731
        self.shapes = shapes
        self.semi_axes, self.hinge = as_t(shapes.semi_axes_m), as_t(shapes.hinge_m)
        self.span, self.edges = as_t(shapes.wing_span_m), as_t(shapes.wing_edges_m)
        self.light = as_t(np.asarray(light, float) / np.linalg.norm(light))
        # each insect's bounding sphere about its centre of mass, as the kernel bounds it (m)
        wing_reach = np.linalg.norm(shapes.hinge_m, axis=-1) + shapes.wing_span_m[..., 1]
        self.reach_m = self.scale * np.maximum(shapes.semi_axes_m.max(1), wing_reach.max(1))
        self.insect_tiles = bool(insect_tiles)
        self.image = torch.zeros((self.height, self.width, 3), dtype=torch.uint8, device=dev)
        self.zbuf = torch.zeros((self.height, self.width), dtype=torch.float32, device=dev)
        self.pix_class = torch.zeros((self.height, self.width), dtype=torch.int32, device=dev)
        self.pix_index = torch.zeros((self.height, self.width), dtype=torch.int32, device=dev)

    def render(self, view: ViewCamera, pose, wing_rotation) -> Frame:
        """Render insects at pose (N, >= 7) with wing matrices (N, MAX_WINGS, 3, 3)."""
        from taichi_insect.kernels.render import render_view

        if (view.width, view.height) != (self.width, self.height):
            raise ValueError("view size differs from the renderer's")
        dt, dev = self.arrays.dtype, self.arrays.device
        pose = torch.as_tensor(np.asarray(pose, float), dtype=dt, device=dev).contiguous()
        wings = torch.as_tensor(np.asarray(wing_rotation, float), dtype=dt, device=dev).contiguous()
        cam = torch.as_tensor(view.vector(), dtype=dt, device=dev)
        start, items = insect_tile_lists(view, np.asarray(pose, float)[:, :3], self.reach_m, TILE_PX,
                                         binned=self.insect_tiles)
        start = torch.as_tensor(start, dtype=torch.int32, device=dev)
        items = torch.as_tensor(items, dtype=torch.int32, device=dev)
        render_view(cam, view.tan_half, *self.arrays.args(self.accelerated), pose, self.semi_axes, self.hinge,
                    wings, self.span, self.edges, self.scale, self.light, self.range_m, self.tol,
                    self.max_steps, start, items, TILE_PX, self.image, self.zbuf, self.pix_class,
                    self.pix_index)
        return Frame(self.image.cpu().numpy().copy(), self.zbuf.cpu().numpy().copy(),
                     self.pix_class.cpu().numpy().copy(), self.pix_index.cpu().numpy().copy())


TILE_PX = 16
"""Side of the square screen tiles over which the renderer bins the insects (pixels)."""


def insect_tile_lists(view: ViewCamera, centres: np.ndarray, reach: np.ndarray, tile: int = TILE_PX,
                      binned: bool = True):
    """Per screen tile, the insects whose bounding sphere (centre (N, 3) m, radius `reach` (N,)
    m) may cover one of its pixels: CSR arrays (start (T + 1,), items (K,)) over the tiles in
    row-major order. Conservative: the sphere's bounding cube in camera coordinates is
    projected (it contains the sphere's image when all its corners are ahead of the eye), and
    a sphere reaching behind the eye goes into every tile. binned=False lists every insect in
    every tile (the brute-force reference)."""
    w, h = view.width, view.height
    n_tx, n_ty = -(-w // tile), -(-h // tile)
    n = len(centres)
    if not binned or n == 0:
        start = np.arange(n_tx * n_ty + 1, dtype=np.int64) * n
        return start, np.tile(np.arange(n), n_tx * n_ty)
    rel = centres - view.eye
    cam = np.stack([rel @ view.right, rel @ view.up, rel @ view.forward], 1)  # (N, 3) right, up, depth
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    corners = cam[:, None, :] + reach[:, None, None] * signs[None]  # (N, 8, 3)
    ahead = corners[..., 2] > 1e-6
    depth = np.where(ahead, corners[..., 2], 1.0)
    th, aspect = view.tan_half, w / h
    col = ((corners[..., 0] / depth / (th * aspect)) + 1.0) * 0.5 * w - 0.5
    row = (1.0 - corners[..., 1] / depth / th) * 0.5 * h - 0.5
    everywhere = ~ahead.all(1)
    tx0 = np.clip(np.floor(col.min(1) - 1) // tile, 0, n_tx - 1).astype(int)
    tx1 = np.clip(np.ceil(col.max(1) + 1) // tile, -1, n_tx - 1).astype(int)
    ty0 = np.clip(np.floor(row.min(1) - 1) // tile, 0, n_ty - 1).astype(int)
    ty1 = np.clip(np.ceil(row.max(1) + 1) // tile, -1, n_ty - 1).astype(int)
    off = (col.max(1) < -1) | (col.min(1) > w) | (row.max(1) < -1) | (row.min(1) > h)
    tx0, tx1 = np.where(everywhere, 0, tx0), np.where(everywhere, n_tx - 1, tx1)
    ty0, ty1 = np.where(everywhere, 0, ty0), np.where(everywhere, n_ty - 1, ty1)
    keep = np.flatnonzero(everywhere | (~off & (tx1 >= tx0) & (ty1 >= ty0)))
    if len(keep) == 0:
        return np.zeros(n_tx * n_ty + 1, np.int64), np.zeros(0, np.int64)
    # every (insect, tile) pair of each insect's tile rectangle, without a loop over insects
    widths = tx1[keep] - tx0[keep] + 1
    counts = widths * (ty1[keep] - ty0[keep] + 1)
    owner = np.repeat(np.arange(len(keep)), counts)
    local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    tiles = (ty0[keep][owner] + local // widths[owner]) * n_tx + tx0[keep][owner] + local % widths[owner]
    insects = keep[owner]
    order = np.lexsort((insects, tiles))
    start = np.zeros(n_tx * n_ty + 1, np.int64)
    np.add.at(start, tiles + 1, 1)
    return np.cumsum(start), insects[order]


def draw_trails(frame: Frame, view: ViewCamera, history: np.ndarray, colour=(40, 40, 230)) -> None:
    """Draw past positions history (T', N, 3) world m as polylines into frame.image, in place:
    the segments between consecutive points that are on screen and not hidden behind the
    drawn surface (the depth buffer), one polyline per visible run of each insect."""
    import cv2

    h, w = frame.zbuf.shape
    t, n = history.shape[:2]
    px, dist = view.project(history.reshape(-1, 3))
    px, dist = px.reshape(t, n, 2), dist.reshape(t, n)
    ok = np.isfinite(px).all(-1)
    col = np.clip(np.nan_to_num(px[..., 0]).round().astype(int), 0, w - 1)
    row = np.clip(np.nan_to_num(px[..., 1]).round().astype(int), 0, h - 1)
    ok &= (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0) & (px[..., 1] < h)
    ok &= dist <= frame.zbuf[row, col] * (1 + 1e-3) + 1e-3
    points = np.stack([col, row], -1).astype(np.int32)
    runs = []
    for i in range(n):
        good = ok[:, i]
        if good.sum() < 2:
            continue
        edges = np.flatnonzero(np.diff(np.concatenate([[0], good.astype(np.int8), [0]])))
        for a, b in zip(edges[0::2], edges[1::2]):
            if b - a >= 2:
                runs.append(np.ascontiguousarray(points[a:b, i]).reshape(-1, 1, 2))
    if runs:
        cv2.polylines(frame.image, runs, False, colour, 1, cv2.LINE_AA)


def follow_view(trajectory, k: int, shapes, width: int, height: int, distance_m: float | None = None,
                scale: float = 1.0) -> ViewCamera:
    """Chase view of insect 0 at frame k: behind it along its mean travel, above and to its side."""
    pos = trajectory.position_m
    travel = pos[-1, 0] - pos[0, 0]
    travel[2] = 0.0
    heading = travel / np.linalg.norm(travel) if np.linalg.norm(travel) > 1e-9 else np.array([1.0, 0.0, 0.0])
    d = distance_m if distance_m is not None else 12.0 * scale * 2 * shapes.semi_axes_m[0, 0]
    side = np.cross([0.0, 0.0, 1.0], heading)
    target = pos[k, 0]
    eye = target - d * heading + 0.45 * d * np.array([0.0, 0.0, 1.0]) + 0.35 * d * side
    return ViewCamera.look_at(eye, target, width, height, fov_deg=55.0)


def overview_view(scene, width: int, height: int) -> ViewCamera:
    """Fixed view of the whole scene from above one corner of its bounds."""
    lo, hi = scene.bounds_min, scene.bounds_max
    centre = 0.5 * (lo + hi)
    centre[2] = scene.ground_height
    size = np.linalg.norm(hi[:2] - lo[:2])
    eye = centre + np.array([-0.55 * size, -0.35 * size, 0.45 * size])
    return ViewCamera.look_at(eye, centre, width, height, fov_deg=50.0)


def swarm_view(trajectory, width: int, height: int, fov_deg: float = 50.0) -> ViewCamera:
    """Fixed view that frames where the insects fly: aimed at the median of all their positions
    over all frames, from above one side, far enough back to hold 90 % of them."""
    pos = trajectory.position_m.reshape(-1, 3)
    pos = pos[np.isfinite(pos).all(1)]
    centre = np.median(pos, axis=0)
    spread = float(np.quantile(np.linalg.norm(pos - centre, axis=1), 0.9)) if len(pos) else 1.0
    distance = max(0.5, spread / math.tan(math.radians(fov_deg) / 2) * 1.2)
    direction = np.array([-0.45, -0.75, 0.5])
    eye = centre + distance * direction / np.linalg.norm(direction)
    return ViewCamera.look_at(eye, centre, width, height, fov_deg=fov_deg)


def swarm_follow_views(trajectory, width: int, height: int, fov_deg: float = 50.0,
                       smooth_s: float = 1.0) -> list:
    """One camera per frame that follows the swarm: aimed at the median position of the insects
    at that frame, from above one side, far enough back to hold 90 % of them; the aim point
    and distance are averaged over `smooth_s` (a steady camera)."""
    t = trajectory.n_frames
    centre, spread = np.zeros((t, 3)), np.zeros(t)
    for k in range(t):
        pos = trajectory.position_m[k]
        pos = pos[np.isfinite(pos).all(1)]
        centre[k] = np.median(pos, axis=0) if len(pos) else 0.0
        spread[k] = float(np.quantile(np.linalg.norm(pos - centre[k], axis=1), 0.9)) if len(pos) else 1.0
    dt = float(np.median(np.diff(trajectory.time_s))) if t > 1 else 1.0
    half = max(0, int(round(0.5 * smooth_s / dt)))
    direction = np.array([-0.45, -0.75, 0.5]) / np.linalg.norm([-0.45, -0.75, 0.5])
    views = []
    for k in range(t):
        sl = slice(max(0, k - half), min(t, k + half + 1))
        c, r = centre[sl].mean(0), spread[sl].mean()
        distance = max(0.5, r / math.tan(math.radians(fov_deg) / 2) * 1.3)
        views.append(ViewCamera.look_at(c + distance * direction, c, width, height, fov_deg=fov_deg))
    return views


def depth_to_grey(depth: np.ndarray) -> np.ndarray:
    """uint8 grey of depth values in [0, 1] (clipped): near bright, 1 (nothing within range) black."""
    return np.round((1.0 - np.clip(depth, 0.0, 1.0)) * 255).astype(np.uint8)


def draw_overlays(frame: Frame, view: ViewCamera, goals: np.ndarray, trail: np.ndarray | None) -> None:
    """A frame's overlays, in place: the spheres `goals` (G, 4) outlined, then the trails of the
    positions `trail` (K, N, 3) world m (None: no trails)."""
    if len(goals):
        draw_goals(frame, view, goals)
    if trail is not None:
        draw_trails(frame, view, trail)


WIND_ARROW_S = 0.5
"""An arrow of the wind overlay is the distance the air travels in this time (s): 0.25 m at 0.5 m/s."""


def wind_lattice(lo, hi, counts=(6, 6, 3)) -> np.ndarray:
    """(P, 3) world m: a lattice of counts points per axis spanning the box [lo, hi]."""
    axes = [np.linspace(a, b, n) if n > 1 else np.array([(a + b) / 2]) for a, b, n in zip(lo, hi, counts)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def draw_wind(frame: Frame, view: ViewCamera, points: np.ndarray, velocity: np.ndarray,
              colour=(200, 140, 30)) -> int:
    """Arrows of the air velocity (P, 3) world m/s at points (P, 3) world m, each the air's travel
    in WIND_ARROW_S, in frame.image, in place; arrows hidden behind a surface (the z-buffer) or
    behind the camera are left out. Returns the number drawn."""
    import cv2

    h, w = frame.zbuf.shape
    tips = points + velocity * WIND_ARROW_S
    (p0, d0), (p1, _) = view.project(points), view.project(tips)
    drawn = 0
    for a, b, d in zip(p0, p1, d0):
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            continue
        x, y = int(round(a[0])), int(round(a[1]))
        if not (0 <= x < w and 0 <= y < h) or frame.zbuf[y, x] < d:
            continue
        cv2.arrowedLine(frame.image, (x, y), (int(round(b[0])), int(round(b[1]))), colour, 1, cv2.LINE_AA,
                        tipLength=0.3)
        drawn += 1
    return drawn


def draw_goals(frame: Frame, view: ViewCamera, goals: np.ndarray, colour=(60, 200, 60)) -> None:
    """Outline each goal sphere (G, 4: centre xyz, radius, world m) in frame.image, in place."""
    import cv2

    h, w = frame.zbuf.shape
    px, dist = view.project(goals[:, :3])
    for (x, y), d, r in zip(px, dist, goals[:, 3]):
        if np.isfinite(x) and np.isfinite(y) and d > 0:
            radius = int(round(r / (d * view.tan_half) * h / 2))
            if -radius <= x < w + radius and -radius <= y < h + radius:
                centre = (int(round(x)), int(round(y)))
                cv2.circle(frame.image, centre, max(radius, 2), colour, 2, cv2.LINE_AA)


def depth_mosaic(depth, path, columns: int | None = None, pixel_scale: int = 3, max_tiles: int = 64) -> dict:
    """Tile the first max_tiles depth images (N, 1, H, W) in [0, 1] into one PNG (near = bright).

    Returns {"png": path, "tiles": n, "grid": [rows, columns]}.
    """
    d = torch.as_tensor(depth).detach().cpu().float().numpy()[:max_tiles, 0]
    n, h, w = d.shape
    cols = columns or int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    gap = 2
    big = np.full((rows * (h * pixel_scale + gap) + gap, cols * (w * pixel_scale + gap) + gap), 40, np.uint8)
    for k in range(n):
        tile = depth_to_grey(d[k])
        tile = np.kron(tile, np.ones((pixel_scale, pixel_scale), np.uint8))
        r, c = divmod(k, cols)
        y, x = gap + r * (h * pixel_scale + gap), gap + c * (w * pixel_scale + gap)
        big[y:y + tile.shape[0], x:x + tile.shape[1]] = tile
    path = save_image(path, big)
    return {"png": str(path), "tiles": n, "grid": [rows, cols]}


def render_trajectory(scene, shapes, trajectory, out_dir, width: int = 640, height: int = 360,
                      fps: float | None = None, view: str = "follow", trails: bool = True,
                      insect_scale: float = 1.0, write_frames: bool = True, camera_resolution: int = 64,
                      camera_range_m: float = 5.0, progress: bool = False, trail_s: float | None = None,
                      goals: bool = False, targets: np.ndarray | None = None, wind=None) -> dict:
    """Render every frame of a trajectory: frames/frame_00000.png..., video.mp4 (H.264; see
    render/video.py), depth_mosaic.png (the insects' eyes at the last frame). view: follow
    (insect 0), overview, swarm (one fixed view of the whole flight) or swarm_follow (a camera
    that follows the swarm); trail_s: trails of the last seconds only (None: the whole
    flight); goals: draw the scene's goal spheres; targets (G, 4) world m: more spheres to
    outline (centre xyz, radius: the insects' own targets); wind: a `WindProbe` of the air the
    insects fly in, drawn as arrows on a lattice over the flight's box (draw_wind). Returns the
    written paths."""
    from taichi_insect.render.video import VideoWriter
    from taichi_insect.scenes.camera import DepthCamera

    out = Path(out_dir)
    (out / "frames").mkdir(parents=True, exist_ok=True)
    arrays = SceneArrays(scene)
    renderer = Renderer(scene, shapes, width, height, insect_scale=insect_scale, scene_arrays=arrays)
    if fps is None:
        fps = 1.0 / float(np.median(np.diff(trajectory.time_s))) if trajectory.n_frames > 1 else 30.0
    video_path = out / "video.mp4"
    writer = VideoWriter(video_path, fps, width, height)
    frames = []
    fixed = overview_view(scene, width, height) if view == "overview" else \
        swarm_view(trajectory, width, height) if view == "swarm" else None
    following = swarm_follow_views(trajectory, width, height) if view == "swarm_follow" else None
    keep = trajectory.n_frames if trail_s is None else max(2, int(round(trail_s * fps)))
    own = np.zeros((0, 4)) if targets is None else np.asarray(targets, float).reshape(-1, 4)
    spheres = np.concatenate([scene.goals.reshape(-1, 4) if goals else np.zeros((0, 4)), own])
    if wind is not None:
        flown = trajectory.position_m.reshape(-1, 3)
        flown = flown[np.isfinite(flown).all(1)]
        lo = np.maximum(flown.min(0) - 0.3, scene.bounds_min)
        hi = np.minimum(flown.max(0) + 0.3, scene.bounds_max)
        lattice = wind_lattice(lo, hi)
        wind_arrows = 0
    bar = progress_bar(trajectory.n_frames, "render", enabled=progress, unit="frame")
    for k in range(trajectory.n_frames):
        if bar is not None:
            bar.update(1)
        cam = fixed or (following[k] if following is not None else
                        follow_view(trajectory, k, shapes, width, height, scale=insect_scale))
        frame = renderer.render(cam, trajectory.pose(k), trajectory.wing_rotation[k])
        draw_overlays(frame, cam, spheres,  # goals and targets in one colour, as eval --video draws them
                      trajectory.position_m[max(0, k + 1 - keep):k + 1] if trails and k > 0 else None)
        if wind is not None:
            wind_arrows += draw_wind(frame, cam, lattice, wind.velocity(lattice, trajectory.time_s[k]))
        writer.write(frame.image)
        if write_frames:
            path = out / "frames" / f"frame_{k:05d}.png"
            save_image(path, frame.image, durable=False)
            frames.append(str(path))
    writer.close()
    if bar is not None:
        bar.close()
    eye = DepthCamera(scene, shapes.n, resolution=camera_resolution, range_m=camera_range_m,
                      mount_m=shapes.camera_mount_m, scene_arrays=arrays)
    depth = eye.render(trajectory.position_m[-1], trajectory.quaternion[-1])
    mosaic = depth_mosaic(depth, out / "depth_mosaic.png")
    return {"frames": frames, "n_frames": trajectory.n_frames, "video": str(video_path),
            "video_codec": writer.codec, "fps": fps, "targets_drawn": 0 if targets is None else len(targets),
            "size": [width, height], "depth_mosaic": mosaic["png"], "view": view,
            "wind_arrows_per_frame": None if wind is None else wind_arrows / max(trajectory.n_frames, 1),
            "contacts": int(trajectory.contact[-1].sum()), "pix_classes": {
                name: int(np.sum(frame.pix_class == code)) for name, code in
                (("sky", L.PIX_SKY), ("ground", L.PIX_GROUND), ("obstacle", L.PIX_OBSTACLE),
                 ("body", L.PIX_BODY), ("wing", L.PIX_WING))}}
