"""A mixed swarm flown by trained policies: the `make demo` main job.

`fly_swarm` gives every species its own `InsectVectorEnv` (built from its policy checkpoint's
environment settings, with the scene, insect count and seed of the demo) in one shared
scene, and steps each at its own control interval while one clock runs the video frames.
Each insect flies one episode: when it ends (time limit, collision, leaving the scene) the
insect is frozen at its last pose instead of being re-spawned, and its outcome is scored
with the same definitions as `eval` (env/success.py).

`fly_policy` flies one checkpoint the same way in its own scene (what `render --policy` draws).

Frames are taken every `frame_period_s` (default: the shortest control interval, the
hoverfly's 21.5 ms). A species with a longer control interval (the shipped Morpho policies:
half a baseline wingbeat, 77 ms) has its body pose interpolated between its control steps
for display (linear position, normalised-linear quaternion) and its wings drawn at the wingbeat phase reached
at the frame time, so that its flapping shows; the physics is not interpolated.

Arrays: positions (T, N, 3) world m; quaternions (T, N, 4) body->world (w, x, y, z);
wingbeat states (T, N, 2, 10) as in `Simulator.wingbeat`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from taichi_insect.physics.kinematics import PHASE, PHASE_WRAP
from taichi_insect.progress import progress_bar
from taichi_insect.rl.eval.body_motion import BodyMotion
from taichi_insect.rl.eval.runner import run_first_episodes
from taichi_insect.rl.ppo.policy import Policy, load_env


@dataclass
class SpeciesFlight:
    """One species' env, policy and recorded control steps."""

    name: str
    checkpoint: str
    task: str
    env: object
    policy: Policy
    period_s: float
    position: list
    quaternion: list
    wingbeat: list
    frozen_at: np.ndarray  # (n,) control step at which the insect's episode ended (-1: still flying)
    collided: np.ndarray  # (n,) bool, its episode ended in a collision
    outcome: dict
    targets_m: np.ndarray | None = None  # (n, 3) world m: each insect's target at its first step
    wind_state: dict | None = None  # the wind field's per-insect state at the first step (first episodes)


def _build(name, checkpoint, n, scene, seed, env_overrides=None):
    """The SpeciesFlight of a checkpoint; name None: whatever one species it flies; scene None:
    the scene of the checkpoint's own env settings; env_overrides: env settings (a section's
    table merges into the checkpoint's)."""
    env, data = load_env(checkpoint, num_envs=n, seed=seed, **({} if scene is None else {"scene": scene}),
                         **(env_overrides or {}))
    flies = sorted(set(env.species_names())) if env.sim is not None else []
    if len(flies) != 1:
        raise ValueError(f"{checkpoint}: a policy flying one species was expected, the checkpoint flies "
                         f"{', '.join(flies) or 'no insect (a stand-in env)'}")
    name = flies[0] if name is None else name
    if flies[0] != name:
        raise ValueError(f"{checkpoint}: a policy for {name} was expected, the checkpoint flies {flies[0]}")
    policy = Policy.load(checkpoint, env, data)
    env.reset(seed=seed, options={"randomize_clocks": False})
    return SpeciesFlight(name, str(checkpoint), env.task.name, env, policy,
                         float(env.period[0]), [], [], [], np.full(n, -1), np.zeros(n, bool), {})


def _record(f: SpeciesFlight):
    sim = f.env.sim
    f.position.append(sim.position.detach().cpu().double().numpy().copy())
    f.quaternion.append(sim.quaternion.detach().cpu().double().numpy().copy())
    f.wingbeat.append(sim.wingbeat.detach().cpu().double().numpy().copy())


def fly_swarm(policies: dict, scene="pillars", insects: int = 256, seconds: float = 3.0, seed: int = 0,
              frame_period_s: float | None = None, progress: bool = True) -> dict:
    """Fly `insects` insects split evenly over the species of `policies` (species -> checkpoint).

    Returns {"flights": [SpeciesFlight], "frame_times_s": (T,), "metrics": {...}}.
    """
    names = list(policies)
    per = [insects // len(names) + (1 if k < insects % len(names) else 0) for k in range(len(names))]
    flights = [_build(nm, policies[nm], n, scene, seed + 1000 * k)
               for k, (nm, n) in enumerate(zip(names, per))]
    return _fly(flights, str(scene), insects, seconds, seed, frame_period_s, progress)


def fly_policy(checkpoint, scene=None, insects: int = 4, seconds: float = 1.0, seed: int = 0,
               species: str | None = None, frame_period_s: float | None = None,
               progress: bool = True, env_overrides: dict | None = None) -> dict:
    """Fly `insects` insects of one checkpoint (file or run dir) in its own env and task, each
    one episode, as `fly_swarm` does. scene None: the scene the checkpoint's env settings give
    (a `goal` policy's `empty`, an `avoid` policy's stage scene); species: the species expected
    (a ValueError when the checkpoint flies another). Returns `fly_swarm`'s record; its one
    flight's env holds the scene flown (`result["flights"][0].env.scene`). env_overrides: env
    settings over the checkpoint's (`render --wind`: {"simulation": {"wind": table}})."""
    flight = _build(species, checkpoint, int(insects), scene, seed, env_overrides)
    return _fly([flight], flight.env.scene.name, insects, seconds, seed, frame_period_s, progress)


def _fly(flights, scene_name, insects, seconds, seed, frame_period_s, progress) -> dict:
    period = frame_period_s or min(f.period_s for f in flights)
    steps = {f.name: int(math.ceil(seconds / f.period_s)) + 1 for f in flights}
    frame_times = np.arange(int(math.floor(seconds / period)) + 1) * period
    t0 = time.perf_counter()
    bar = progress_bar(sum(steps.values()), "swarm", enabled=progress, unit="step")
    for f in flights:
        env = f.env
        n = env.num_envs
        amp, freq = [], []
        motion = BodyMotion(n)
        period_s = env.control_period_s().cpu()
        _record(f)

        def on_step(k, action, flying, f=f, env=env, amp=amp, freq=freq, motion=motion):
            if k == 0:
                f.targets_m = env.target_m().cpu().numpy().copy()
                f.wind_state = {name: v.clone() for name, v in env.wind.state_dict().items()}
            if k > 0:
                _record(f)
                if bar is not None:
                    bar.update(1)
            a_deg, f_hz = env.wing_commands(action)
            amp.append(a_deg[flying].flatten())
            freq.append(f_hz[flying].flatten())
            motion.observe(env.sim, flying)

        run = run_first_episodes(env, f.policy, steps[f.name], on_step=on_step, stop_when_done=False)
        _record(f)
        if bar is not None:
            bar.update(1)
        ended = run.ended
        f.frozen_at = np.where(ended.numpy(), run.ended_at.numpy(), -1)
        f.collided = (run.records["collision"].bool() & ended).numpy() if run.records else np.zeros(n, bool)
        idx = torch.nonzero(ended).flatten()
        if len(idx):
            motion.end_episodes(idx, run.records["length"][idx], period_s[idx])
        still = torch.nonzero(~ended).flatten()
        motion.end_episodes(still, run.tracker.length[still], period_s[still])  # flown so far
        f.outcome = _outcome(f, run, torch.cat(amp), torch.cat(freq))
        f.outcome["body_motion"] = motion.summary(torch.ones(n, dtype=torch.bool))
    if bar is not None:
        bar.close()
    metrics = {"scene": scene_name, "insects": int(insects), "seconds": float(seconds), "seed": int(seed),
               "frame_period_s": float(period), "frames": len(frame_times),
               "simulation_wall_s": time.perf_counter() - t0,
               "species": {f.name: f.outcome for f in flights}}
    return {"flights": flights, "frame_times_s": frame_times, "metrics": metrics}


def _outcome(f: SpeciesFlight, run, amp, freq) -> dict:
    n = f.env.num_envs
    ended = run.ended
    rec = {k: v[ended] for k, v in run.records.items()}
    count = int(ended.sum())
    success = rec["success"].bool() if count else torch.zeros(0, dtype=torch.bool)
    ttg = rec["time_to_goal_s"].double() if count else torch.zeros(0)
    st = f.env.sim.species[0].statistics
    return {"checkpoint": f.checkpoint, "task": f.task, "insects": n,
            "control_period_s": f.period_s, "episode_s": float(f.env.max_steps[0]) * f.period_s,
            "episodes_ended": count, "still_flying": int((~ended).sum()),
            "success_rate_of_ended": float(success.double().mean()) if count else float("nan"),
            "collisions": int(rec["collision"].sum()) if count else 0,
            "terminations": int(rec["terminated"].sum()) if count else 0,
            "reached_goal": int(run.tracker.reached[~ended].sum()) + int((~torch.isnan(ttg)).sum()),
            "time_to_goal_s": float(ttg[success].mean()) if bool(success.any()) else float("nan"),
            "amplitude_deg": [float(amp.mean()), float(amp.std())],
            "frequency_hz": [float(freq.mean()), float(freq.std())],
            "measured_amplitude_deg": [st["amplitude_mean_deg"], st["amplitude_sd_deg"]],
            "measured_frequency_hz": [st["frequency_mean_hz"], st["frequency_sd_hz"]]}


def display_poses(f: SpeciesFlight, frame_times_s):
    """(position (T, n, 3), quaternion (T, n, 4), wingbeat (T, n, 2, 10)) of one species at the
    frame times: interpolated between control steps, frozen after each insect's episode end."""
    pos, quat, wb = np.stack(f.position), np.stack(f.quaternion), np.stack(f.wingbeat)
    last = len(pos) - 1
    s = np.asarray(frame_times_s) / f.period_s
    k = np.minimum(np.floor(s).astype(int), last)
    frac = np.where(k < last, s - k, 0.0)
    k1 = np.minimum(k + 1, last)
    # frozen insects: hold the pose of the control step before their episode ended
    stop = np.where(f.frozen_at < 0, last + 1, f.frozen_at - 1)
    ka = np.minimum(k[:, None], stop[None])
    kb = np.minimum(k1[:, None], stop[None])
    fr = np.where(k[:, None] < stop[None], frac[:, None], 0.0)
    cols = np.arange(pos.shape[1])[None]
    p = pos[ka, cols] * (1 - fr[..., None]) + pos[kb, cols] * fr[..., None]
    qa, qb = quat[ka, cols], quat[kb, cols]
    qb = np.where(((qa * qb).sum(-1, keepdims=True)) < 0, -qb, qb)
    q = qa * (1 - fr[..., None]) + qb * fr[..., None]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    w = wb[ka, cols].copy()
    dphase = wb[kb, cols][..., PHASE] - wb[ka, cols][..., PHASE]
    dphase = np.where(dphase < -0.5 * PHASE_WRAP, dphase + PHASE_WRAP, dphase)  # a wrap between frames
    w[..., PHASE] += fr[..., None] * dphase
    return p, q, w


def swarm_trajectory(result):
    """(InsectShapes, Trajectory) of every insect of a `fly_swarm` result, species in order."""
    from taichi_insect.render.flight import wing_matrices
    from taichi_insect.render.poses import InsectShapes, Trajectory

    times = result["frame_times_s"]
    shapes, pos, quat, wings, contact = [], [], [], [], []
    for f in result["flights"]:
        p, q, w = display_poses(f, times)
        shapes.append(InsectShapes.from_species(f.env.sim.species[0], f.env.num_envs))
        pos.append(p)
        quat.append(q)
        wings.append(np.stack([wing_matrices(f.env.sim, w[k]) for k in range(len(times))]))
        contact.append((times[:, None] >= (f.frozen_at[None] - 1) * f.period_s) & f.collided[None])
    return InsectShapes.concat(shapes), Trajectory(times, np.concatenate(pos, 1), np.concatenate(quat, 1),
                                                   np.concatenate(wings, 1), np.concatenate(contact, 1))


def target_markers(flight: SpeciesFlight) -> np.ndarray:
    """(G, 4) spheres (centre xyz, radius; world m) to draw for a flight's targets: for a task
    with one fixed target per insect of its own drawing (`goal`), each insect's target with the
    reach radius; otherwise none (G = 0: `avoid` flies to its scene's goal region, drawn as the
    scene's; the follow tasks' targets move)."""
    env = flight.env
    if flight.targets_m is None or not env.task.reaches_target or env.task.absolute:
        return np.zeros((0, 4))
    radius = env.reach_radius.cpu().numpy()
    return np.concatenate([flight.targets_m, radius[:, None]], 1)
