"""Camera benchmark: rays per second, grid-accelerated and brute force, against obstacle count.

Scenes: random vertical cylinders and boxes (half each, radius or half side 0.1-0.3 m,
height 1-4 m) at a constant density of `density_per_m2`, in a square region whose side
grows with the count, so that a ray meets statistically the same surroundings at every
count; insects fly at 0.5-2.5 m with random yaw and pitch within +-0.3 rad, inside the
region. What changes with the count is how many obstacles a brute-force ray evaluates.

Insects in view (`insect_camera_bench`): N hoverflies in one world (one group) spread at random
over a box of the `pillars` scene (the spread box: its whole obstacle region at 0.5-2.5 m; the
dense box: 2 x 2 x 1 m at its centre), each camera seeing the others' bodies through the insects'
grid; timed against the same camera, scene and poses without insects, alternating renders in one
run (the figure is the ratio of the medians).

Brute force costs O(M) per step: it is measured on `brute_insects(M)` insects (fewer as
M grows) at the same resolution, once per M; rays/s is a rate, independent of N for
the brute-force loop, and the output says how many insects each figure used.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import torch

from taichi_insect import backend
from taichi_insect.progress import track


def bench_scene(count: int, density_per_m2: float = 0.25, seed: int = 0):
    """A `Scene` of `count` random pillars at constant density (see the module docstring)."""
    from taichi_insect.scenes.scene import make_scene

    rng = np.random.default_rng(seed)
    half = 0.5 * math.sqrt(count / density_per_m2)
    xy = rng.uniform(-half, half, (count, 2))
    size = rng.uniform(0.1, 0.3, count)
    height = rng.uniform(1.0, 4.0, count)
    obs = []
    for (x, y), s, h, box in zip(xy, size, height, rng.uniform(size=count) < 0.5):
        if box:
            obs.append({"kind": "box", "center_m": [x, y, h / 2], "half_size_m": [s, s, h / 2],
                        "yaw_deg": float(rng.uniform(0, 90))})
        else:
            obs.append({"kind": "cylinder", "base_m": [x, y, 0.0], "radius_m": s, "height_m": h})
    pad = 1.0
    return make_scene(obs, [-half - pad, -half - pad, 0.0], [half + pad, half + pad, 5.0],
                      name=f"bench{count}")


def bench_poses(scene, n: int, seed: int = 1) -> torch.Tensor:
    """(n, 7) poses inside the scene's region (see the module docstring)."""
    rng = np.random.default_rng(seed)
    lo, hi = scene.bounds_min[:2] + 1.0, scene.bounds_max[:2] - 1.0
    pos = np.column_stack([rng.uniform(lo, hi, (n, 2)), rng.uniform(0.5, 2.5, n)])
    yaw = rng.uniform(-math.pi, math.pi, n)
    pitch = rng.uniform(-0.3, 0.3, n)
    quat = np.column_stack([np.cos(yaw / 2) * np.cos(-pitch / 2), -np.sin(yaw / 2) * np.sin(-pitch / 2),
                            np.cos(yaw / 2) * np.sin(-pitch / 2), np.sin(yaw / 2) * np.cos(-pitch / 2)])
    cfg = backend.current()
    return torch.as_tensor(np.column_stack([pos, quat]), dtype=cfg.torch_dtype, device=cfg.torch_device)


def brute_insects(count: int, n_max: int = 64) -> int:
    """Insects used to time brute force at `count` obstacles: 640 / count, clipped to [1, n_max]."""
    return int(np.clip(640 // max(count, 1), 1, n_max))


def _rate(cam, pose, min_time_s: float, warm_up: bool = True) -> tuple[float, int]:
    """(rays per second, repeats) of cam.render_pose, after one warm-up call if asked (the
    brute-force path shares the compiled kernel, so it needs none)."""
    if warm_up:
        cam.render_pose(pose)
    rays = cam.n * cam.resolution**2
    reps, start = 0, time.perf_counter()
    while True:
        cam.render_pose(pose)
        reps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_time_s:
            return rays * reps / elapsed, reps


def camera_bench(counts=(10, 100, 1000, 10000), insects=(64, 1024), resolution: int = 64,
                 range_m: float = 5.0, min_time_s: float = 0.5, brute: bool = True, log=None,
                 progress: bool = False, swarm=(), swarm_repeats: int = 3) -> dict:
    """Run the benchmark; return a JSON-able dict (rates in rays/s, ratios, targets); with swarm
    sizes, "insects_in_view": `insect_camera_bench` at those sizes (empty: not run)."""
    from taichi_insect.scenes.camera import DepthCamera, SceneArrays

    cfg = backend.ensure()
    rows = []
    for count in track(counts, "bench camera", enabled=progress, unit="scene"):
        scene = bench_scene(count)
        arrays = SceneArrays(scene)
        row = {"obstacles": count, "grid": arrays.grid.stats(), "accelerated_rays_per_s": {}}
        for n in insects:
            cam = DepthCamera(scene, n, resolution=resolution, range_m=range_m, scene_arrays=arrays)
            rate, reps = _rate(cam, bench_poses(scene, n), min_time_s)
            row["accelerated_rays_per_s"][str(n)] = rate
            if log:
                log(f"camera bench: {count} obstacles, N={n}: accelerated {rate:.3g} rays/s ({reps} renders)")
        if brute:
            nb = brute_insects(count)
            cam = DepthCamera(scene, nb, resolution=resolution, range_m=range_m, scene_arrays=arrays,
                              accelerated=False)
            rate, reps = _rate(cam, bench_poses(scene, nb), min_time_s, warm_up=False)
            row["brute_force_rays_per_s"] = rate
            row["brute_force_insects"] = nb
            row["speedup_vs_brute"] = {k: v / rate for k, v in row["accelerated_rays_per_s"].items()}
            if log:
                log(f"camera bench: {count} obstacles: brute force {rate:.3g} rays/s on {nb} insects")
        rows.append(row)
    out = {"resolution": [resolution, resolution], "range_m": range_m, "precision": cfg.precision,
           "arch": cfg.arch, "threads": cfg.threads, "cpu_count": os.cpu_count(), "rows": rows,
           "note": ("constant obstacle density (0.25 per m^2); brute force timed once per obstacle count "
                    "on brute_force_insects insects (rays/s does not depend on N for it)")}
    by = {r["obstacles"]: r for r in rows}
    if 10 in by and 1000 in by:
        targets = {}
        for n in map(str, insects):
            cost = by[10]["accelerated_rays_per_s"][n] / by[1000]["accelerated_rays_per_s"][n]
            targets[n] = {"cost_1000_over_10": cost, "cost_target_met": cost <= 2.0}
            if brute:
                speed = by[1000]["speedup_vs_brute"][n]
                targets[n].update({"speedup_vs_brute_at_1000": speed, "speedup_target_met": speed >= 20.0})
        out["targets"] = targets
    if swarm:
        out["insects_in_view"] = insect_camera_bench(swarm, resolution=resolution, range_m=range_m,
                                                     repeats=swarm_repeats, log=log, progress=progress)
    return out


SWARM_BOXES = {"spread": ([-3.5, -3.5, 0.5], [3.5, 3.5, 2.5]), "dense": ([-1.0, -1.0, 1.0], [1.0, 1.0, 2.0])}
"""The swarm boxes of `insect_camera_bench` (world m, in the pillars scene)."""


def swarm_poses(n: int, box_min, box_max, seed: int = 2) -> np.ndarray:
    """(n, 7) poses uniform in the box (world m), random yaw, pitch within +-0.3 rad."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(box_min, box_max, (n, 3))
    yaw = rng.uniform(-math.pi, math.pi, n)
    pitch = rng.uniform(-0.3, 0.3, n)
    quat = np.column_stack([np.cos(yaw / 2) * np.cos(-pitch / 2), -np.sin(yaw / 2) * np.sin(-pitch / 2),
                            np.cos(yaw / 2) * np.sin(-pitch / 2), np.sin(yaw / 2) * np.cos(-pitch / 2)])
    return np.column_stack([pos, quat])


def insect_camera_bench(insects=(256, 1024, 4096), boxes=("spread", "dense"), resolution: int = 64,
                        range_m: float = 5.0, repeats: int = 3, cell_m: float | None = None, log=None,
                        progress: bool = False) -> dict:
    """Camera cost with the other insects visible over the cost without them (see the module
    docstring): per box and N, the median seconds per render of each, their ratio, the grid's
    rebuild time, and how much of the images the bodies cover."""
    from taichi_insect.kernels.sdf_layout import INSECT_ID0
    from taichi_insect.physics.species import body_semi_axes_m, load_species
    from taichi_insect.scenes.camera import DepthCamera, SceneArrays
    from taichi_insect.scenes.insect_grid import InsectGrid
    from taichi_insect.scenes.scene import load_scene

    cfg = backend.ensure()
    scene = load_scene("pillars")
    arrays = SceneArrays(scene)
    axes = body_semi_axes_m(load_species("hoverfly"))
    rows = []
    for box in boxes:
        for n in track(insects, f"bench camera insects ({box})", enabled=progress, unit="swarm"):
            pose = torch.as_tensor(swarm_poses(n, *SWARM_BOXES[box]), dtype=cfg.torch_dtype,
                                   device=cfg.torch_device)
            cam = DepthCamera(scene, n, resolution=resolution, range_m=range_m, mount_m=[axes[0], 0.0, 0.0],
                              body_semi_axes_m=axes, scene_arrays=arrays)
            grid = InsectGrid(scene.bounds_min, scene.bounds_max, float(axes.max()), n, cell_m=cell_m,
                              device=cfg.torch_device, dtype=cfg.torch_dtype)
            t0 = time.perf_counter()
            grid.rebuild(pose[:, :3])
            rebuild_s = time.perf_counter() - t0
            cam.render_pose(pose)                    # compile both variants, warm the caches
            cam.render_pose(pose, insects=grid)
            seen = cam.ids <= INSECT_ID0
            with_s, without_s = [], []
            for _ in range(repeats):
                for grid_or_none, times in ((None, without_s), (grid, with_s)):
                    t0 = time.perf_counter()
                    cam.render_pose(pose, insects=grid_or_none)
                    times.append(time.perf_counter() - t0)
            ratio = float(np.median(with_s) / np.median(without_s))
            rows.append({"box": box, "box_m": SWARM_BOXES[box], "insects": n, "grid": grid.stats(),
                         "rebuild_s": rebuild_s, "without_insects_s": float(np.median(without_s)),
                         "with_insects_s": float(np.median(with_s)), "with_over_without": ratio,
                         "with_over_without_repeats": [a / b for a, b in zip(with_s, without_s)],
                         "insect_pixel_fraction": float(seen.float().mean()),
                         "images_seeing_insects": float(seen.flatten(1).any(1).float().mean())})
            if log:
                log(f"camera bench: {n} insects ({box}): with insects {ratio:.3g} x the camera without "
                    f"({np.median(with_s):.3g} s against {np.median(without_s):.3g} s per render)")
    at = [r for r in rows if r["insects"] == max(insects)]
    return {"scene": "pillars", "species": "hoverfly", "resolution": [resolution, resolution],
            "range_m": range_m, "repeats": repeats, "rows": rows,
            "target": {"insects": max(insects), "max_ratio": 1.5,
                       "ratio": {r["box"]: r["with_over_without"] for r in at},
                       "met": all(r["with_over_without"] <= 1.5 for r in at)}}


def render_bench(sizes=((640, 360), (1280, 720)), insects=(256, 4096), brute_max: int = 256,
                 frames: int = 3, scene_name: str = "pillars", log=None, progress: bool = False) -> dict:
    """Third-person renderer frames/s (the demo's overview view, Morpho and hoverfly shapes 6x
    enlarged, a straight-flight swarm), with the insects binned over screen tiles and, up to
    `brute_max` insects, testing every insect at every pixel, in the same run."""
    from taichi_insect.physics.species import load_species
    from taichi_insect.render.poses import InsectShapes, Trajectory, straight_flight
    from taichi_insect.render.render import Renderer, overview_view
    from taichi_insect.scenes.scene import load_scene

    cfg = backend.ensure()
    scene = load_scene(scene_name)
    rows = []
    for n in track(insects, "bench render", enabled=progress, unit="swarm"):
        parts = [straight_flight(scene, load_species(s), n // 2, 0.2, 25.0, seed=k)
                 for k, s in enumerate(("hoverfly", "morpho"))]
        shapes = InsectShapes.concat([p[0] for p in parts])
        traj = Trajectory(parts[0][1].time_s, np.concatenate([p[1].position_m for p in parts], 1),
                          np.concatenate([p[1].quaternion for p in parts], 1),
                          np.concatenate([p[1].wing_rotation for p in parts], 1))
        for w, h in sizes:
            view = overview_view(scene, w, h)
            row = {"insects": n, "size": [w, h]}
            for label, binned in (("tiled", True), ("every_insect", False)):
                if not binned and n > brute_max:
                    continue
                r = Renderer(scene, shapes, w, h, insect_scale=6.0, insect_tiles=binned)
                r.render(view, traj.pose(0), traj.wing_rotation[0])  # compile, warm caches
                t0 = time.perf_counter()
                for k in range(frames):
                    r.render(view, traj.pose(k), traj.wing_rotation[k])
                row[f"{label}_frames_per_s"] = frames / (time.perf_counter() - t0)
            if "every_insect_frames_per_s" in row:
                row["tiled_over_every_insect"] = (row["tiled_frames_per_s"]
                                                  / row["every_insect_frames_per_s"])
            rows.append(row)
            if log:
                log(f"render bench: {n} insects at {w}x{h}: {row['tiled_frames_per_s']:.3g} frames/s")
    return {"benchmark": "render", "arch": cfg.arch, "threads": cfg.threads, "cpu_count": os.cpu_count(),
            "scene": scene_name, "view": "overview", "rows": rows}
