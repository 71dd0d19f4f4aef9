"""`eval --video`: the first K episodes of an evaluation, drawn one after another, each frame with
the insect's own depth view inset (render/episodes.py).

`EpisodeRecorder(k)` is handed to `evaluate(..., recorder=...)`: before each control step it
copies the first k insects' pose, wingbeat state and target, and, where the task sees (`avoid`),
the depth image the policy is given for that step. It only reads the env, so the evaluation's
figures are the same with it as without (tests/test_eval_video.py). `write_video(recorder, path)`
then draws episode i = sub-environment i from its spawn to the last control step before its
episode ended (the env re-spawns the insect at the step that ends it), at `fps` frames per second
of simulated time: body poses are interpolated between control steps and the wings drawn at the
wingbeat phase reached at the frame time (swarm.display_poses, as the demo does), and the inset
shows the depth image of the control step in force. For a policy without vision the inset is
the same depth camera (the env's image size, field of view and range) rendered from the drawn
poses, labelled as not seen by the policy.

Arrays recorded per control step: position (k, 3) world m, quaternion (k, 4) body->world
(w, x, y, z), wingbeat (N, 2, 10) of every insect (the wing matrices are computed over the
env's simulator), target (k, 3) world m, depth (k, H, W) float32 in [0, 1].
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

DEPTH_SEEN = "depth image the policy sees"
DEPTH_NOT_SEEN = "depth camera (not a policy input)"


class EpisodeRecorder:
    """Record the first `episodes` sub-environments of an eval run (see the module docstring)."""

    def __init__(self, episodes: int):
        if episodes < 1:
            raise ValueError(f"--video-episodes must be >= 1; got {episodes}")
        self.episodes = int(episodes)
        self.position, self.quaternion, self.wingbeat, self.target, self.depth = [], [], [], [], []
        self.env = self.ended_at = None
        self.records = {}

    def observe(self, env) -> None:
        """Copy the first k insects' state before a control step (reads only); the caller stops
        calling once the k recorded episodes have all ended."""
        if not self.position:  # the first step: the env is checked once
            if env.sim is None:
                raise ValueError("eval --video draws insects; this env has no insect simulator (a stand-in "
                                 "env)")
            if self.episodes > env.num_envs:
                raise ValueError(f"--video-episodes {self.episodes} exceeds the {env.num_envs} episodes "
                                 "evaluated")
        k, sim = self.episodes, env.sim
        as_np = lambda t: t.detach().cpu().double().numpy().copy()  # noqa: E731
        self.position.append(as_np(sim.position[:k]))
        self.quaternion.append(as_np(sim.quaternion[:k]))
        self.wingbeat.append(as_np(sim.wingbeat[:k]))
        self.target.append(as_np(env.target_m()[:k]))
        if "depth" in env.obs:
            self.depth.append(env.obs["depth"][:k, 0].detach().cpu().float().numpy().copy())

    def finish(self, env, run) -> None:
        """Keep the env and the first episodes' ends and outcomes (a FirstEpisodes record)."""
        k = self.episodes
        self.env = env
        self.ended_at = run.ended_at[:k].numpy().copy()
        self.records = {key: run.records[key][:k].clone() for key in ("success", "collision", "terminated")
                        if key in run.records}


def outcome(recorder: EpisodeRecorder, i: int) -> str:
    """Episode i's end in words, as eval scores it (env/success.py)."""
    if recorder.ended_at[i] < 0:
        return "still flying at the end"
    if bool(recorder.records["success"][i]):
        return "success"
    if bool(recorder.records["collision"][i]):
        return "collision"
    return "terminated" if bool(recorder.records["terminated"][i]) else "time limit, no success"


def clips(recorder: EpisodeRecorder, fps: float) -> list:
    """The EpisodeClips of the recorded episodes (render/episodes.py), frames every 1 / fps s."""
    from taichi_insect.render.episodes import EpisodeClip
    from taichi_insect.render.flight import wing_matrices
    from taichi_insect.render.poses import InsectShapes, Trajectory
    from taichi_insect.rl.eval.swarm import display_poses

    env, sim = recorder.env, recorder.env.sim
    pos, quat = np.stack(recorder.position), np.stack(recorder.quaternion)
    wb, tgt = np.stack(recorder.wingbeat), np.stack(recorder.target)
    depth = np.stack(recorder.depth) if recorder.depth else None
    period = env.control_period_s().cpu().numpy()
    radius = env.reach_radius.detach().cpu().double().numpy()
    species = [sim.species[s] for s in env.species_index]
    out = []
    for i in range(recorder.episodes):
        end = int(recorder.ended_at[i])
        steps = end if end > 0 else len(pos)  # recorded steps of the episode (the last: before its end)
        times = np.arange(int(np.floor((steps - 1) * period[i] * fps + 1e-9)) + 1) / fps
        one = SimpleNamespace(position=pos[:, i:i + 1], quaternion=quat[:, i:i + 1],
                              wingbeat=wb[:, i:i + 1], period_s=float(period[i]),
                              frozen_at=np.array([end if end > 0 else -1]))
        p, q, w = display_poses(one, times)
        wings = wing_matrices(sim, w[:, 0], rows=np.full(len(times), i))[:, None]  # (frames, 1, wings, 3, 3)
        step = np.minimum(np.floor(times / period[i] + 1e-9).astype(int), steps - 1)
        target = np.concatenate([tgt[step[-1], i], [radius[i]]])
        caption = f"episode {i + 1}/{recorder.episodes}  t = {{t}} s  {outcome(recorder, i)}"
        out.append(EpisodeClip(InsectShapes.from_species(species[i], 1),
                               Trajectory(times, p, q, wings, np.zeros((len(times), 1), bool)),
                               None if depth is None else depth[step, i], caption, target))
    return out


def check_options(path, width: int, height: int, fps: float) -> None:
    """A ValueError naming the option unless the video's path, size and rate are usable."""
    import math
    from pathlib import Path

    if Path(path).suffix.lower() != ".mp4":
        raise ValueError(f"--video must name an .mp4 file; got {path}")
    if not (16 <= width <= 7680 and 16 <= height <= 4320):
        raise ValueError(f"--video-width must lie in [16, 7680] and --video-height in [16, 4320] pixels; "
                         f"got {width} x {height}")
    if not (math.isfinite(fps) and 0 < fps <= 240):
        raise ValueError(f"--video-fps must lie in (0, 240]; got {fps}")


def write_video(recorder: EpisodeRecorder, path, width: int = 640, height: int = 360, fps: float = 30.0,
                insect_scale: float = 1.0, progress: bool = False) -> dict:
    """Draw the recorded episodes into the MP4 at `path` (atomically). Returns the video's
    record: path, codec, frames per episode, the inset's pixel rectangle (x, y, w, h), what the
    inset shows, and each episode's outcome."""
    from taichi_insect.render.episodes import write_episode_video

    check_options(path, width, height, fps)
    if recorder.env is None:
        raise ValueError("no episode was recorded")
    env = recorder.env
    cfg = env.config.sensors
    seen = bool(recorder.depth)
    result = write_episode_video(env.scene, clips(recorder, fps), path, width, height, fps,
                                 insect_scale=insect_scale,
                                 camera={"resolution": cfg.image_size, "fov_deg": cfg.fov_deg,
                                         "range_m": cfg.depth_range_m},
                                 inset_label=DEPTH_SEEN if seen else DEPTH_NOT_SEEN, progress=progress)
    result.update({"episodes": recorder.episodes, "scene": env.scene.name,
                   "inset": DEPTH_SEEN if seen else DEPTH_NOT_SEEN + ": this policy flies without vision",
                   "outcomes": [outcome(recorder, i) for i in range(recorder.episodes)]})
    return result
