"""A video of single-insect episodes one after another, each frame with the insect's own depth
view inset in its top-right corner (what `eval --video` writes).

`EpisodeClip`: one insect's flight (`InsectShapes` and `Trajectory` of that one insect), its depth
images at the frames ((T, H, W) in [0, 1], 1 = nothing within range, as the env's camera gives
them; None: rendered here from the drawn poses by a `DepthCamera` of `camera` settings), a
caption and the target sphere to outline. `write_episode_video(scene, clips, path, ...)` draws
the clips in order into one H.264 MP4 (render/video.py; written atomically): a chase view of
the insect (render.follow_view), its trail, the scene's goals and its target outlined, the depth
inset (near = bright) and, on frames at least CAPTION_MIN_HEIGHT pixels high, the caption.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taichi_insect.render.poses import InsectShapes, Trajectory
from taichi_insect.render.render import Renderer, depth_to_grey, draw_overlays, follow_view
from taichi_insect.scenes.camera import DepthCamera, SceneArrays

CAPTION_MIN_HEIGHT = 120
"""Frames lower than this (pixels) carry no text, only the picture and the inset."""


@dataclass
class EpisodeClip:
    """One episode of one insect. shapes: InsectShapes of 1 insect; trajectory: its Trajectory
    (T frames, N = 1); depth: (T, H, W) float in [0, 1] or None (rendered from the poses);
    caption: a line of text, `{t}` replaced by the frame's time (s); target: (4,) centre xyz and
    radius (world m) or None."""

    shapes: InsectShapes
    trajectory: Trajectory
    depth: np.ndarray | None
    caption: str
    target: np.ndarray | None = None


def inset_rect(width: int, height: int, fraction: float = 0.3) -> tuple[int, int, int]:
    """(x, y, side) pixels of the square depth inset in the top-right corner: a side of
    `fraction` of the frame's smaller dimension (at least 8 px), inside a 1-px border."""
    side = max(8, int(round(fraction * min(width, height))))
    margin = max(1, height // 60)
    return width - side - margin - 1, margin + 1, side


def draw_inset(image: np.ndarray, depth: np.ndarray, rect, label: str | None = None) -> None:
    """Draw a depth image (H', W') in [0, 1] (near = bright) into image (H, W, 3) uint8 BGR at
    rect (x, y, side), scaled by nearest pixel, with a light border; in place."""
    import cv2

    x, y, side = rect
    tile = depth_to_grey(np.nan_to_num(depth, nan=1.0))
    tile = cv2.resize(tile, (side, side), interpolation=cv2.INTER_NEAREST)
    cv2.rectangle(image, (x - 1, y - 1), (x + side, y + side), (200, 200, 200), 1)
    image[y:y + side, x:x + side] = tile[..., None]
    if label and image.shape[0] >= CAPTION_MIN_HEIGHT:
        _text(image, label, (x, y + side + 14), scale=0.4, right=x + side)


def _text(image, text, origin, scale=0.5, right=None):
    """Text with a dark outline, readable on sky and ground; right: its right end (pixels)."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    if right is not None:
        width = cv2.getTextSize(text, font, scale, 1)[0][0]
        origin = (max(0, right - width), origin[1])
    cv2.putText(image, text, origin, font, scale, (20, 20, 20), 2, cv2.LINE_AA)
    cv2.putText(image, text, origin, font, scale, (240, 240, 240), 1, cv2.LINE_AA)


def write_episode_video(scene, clips, path, width: int = 640, height: int = 360, fps: float = 30.0,
                        insect_scale: float = 1.0, trails: bool = True, camera: dict | None = None,
                        inset_label: str | None = None, progress: bool = False) -> dict:
    """Render `clips` (EpisodeClip) one after another into the MP4 at `path`. camera: the
    DepthCamera settings (resolution, fov_deg, range_m) for clips without depth images.
    Returns the path, codec, frame counts, size and the inset's rectangle."""
    from taichi_insect.progress import close, progress_bar
    from taichi_insect.render.video import VideoWriter

    arrays = SceneArrays(scene)
    rect = inset_rect(width, height)
    total = sum(c.trajectory.n_frames for c in clips)
    bar = progress_bar(total, "video", enabled=progress, unit="frame")
    writer = VideoWriter(path, fps, width, height)
    try:
        for clip in clips:
            traj = clip.trajectory
            renderer = Renderer(scene, clip.shapes, width, height, insect_scale=insect_scale,
                                scene_arrays=arrays)
            eye = None
            if clip.depth is None:
                eye = DepthCamera(scene, 1, mount_m=clip.shapes.camera_mount_m, scene_arrays=arrays,
                                  **(camera or {}))
            goals = scene.goals if clip.target is None else np.concatenate(
                [scene.goals.reshape(-1, 4), np.asarray(clip.target, float).reshape(1, 4)])
            for k in range(traj.n_frames):
                view = follow_view(traj, k, clip.shapes, width, height, scale=insect_scale)
                frame = renderer.render(view, traj.pose(k), traj.wing_rotation[k])
                draw_overlays(frame, view, goals, traj.position_m[:k + 1] if trails and k > 0 else None)
                depth = clip.depth[k] if eye is None else \
                    eye.render(traj.position_m[k], traj.quaternion[k])[0, 0].cpu().numpy()
                image = frame.image
                draw_inset(image, depth, rect, inset_label)
                if height >= CAPTION_MIN_HEIGHT:
                    _text(image, clip.caption.replace("{t}", f"{traj.time_s[k]:.2f}"), (8, height - 10))
                writer.write(image)
                if bar is not None:
                    bar.update(1)
    except BaseException:
        writer.abort()
        raise
    finally:
        close(bar)
    writer.close()
    x, y, side = rect
    return {"video": str(path), "video_codec": writer.codec, "fps": float(fps), "size": [width, height],
            "frames": int(total),
            "frames_per_episode": [c.trajectory.n_frames for c in clips], "inset_px": [x, y, side, side]}
