"""`eval`: a trained policy's success rate, collision rate, time to goal, return and wing commands.

K episodes = K sub-environments each flying its first episode from an aligned clock, with
the deterministic policy (the Gaussian mean, clipped to [-1, 1]). Success as defined in
env/success.py; `closest_approach_m` gives the percentiles of each episode's nearest distance to
its target (m), how near the failures came. Returns are reported under the policy's learned
reward weights (the ones it was trained with at the checkpoint) and under the configured
initial weights. Commanded amplitude (deg, both sides) and frequency (Hz) are averaged over
every control step of every episode, per species, next to the species' measured mean and
SD; so is the body motion (body_motion.py: angular speed, roll, net heading turn rate), which
tells a policy that flies level from one that reaches its goals spinning. Where insects share
worlds (simulation.insects_per_world), `insect_collision_rate` is the share of episodes that
touched another insect; `collision_rate` counts those with the scene's collisions. On the
`track` task, `tracking` holds how the references were followed (tracking.py: the reference time
flown before termination, the error over the time flown, per-episode and per-track records).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from taichi_insect.analysis import fidelity
from taichi_insect.atomic import write_text
from taichi_insect.progress import close, progress_bar
from taichi_insect.rl.env.rewards import weighted_reward
from taichi_insect.rl.eval.body_motion import BodyMotion
from taichi_insect.rl.eval.recovery import recovery_summary
from taichi_insect.rl.eval.runner import run_first_episodes
from taichi_insect.rl.eval.tracking import StepErrors, tracking_summary
from taichi_insect.rl.ppo import checkpoint as ckpt
from taichi_insect.rl.ppo.policy import Policy, load_env, saved_reward_weights


def _mean_sd(x: torch.Tensor) -> tuple[float, float]:
    return (float(x.mean()), float(x.std())) if x.numel() > 1 else (float("nan"), float("nan"))


def _quantiles(x: torch.Tensor) -> dict:
    """10th, 50th and 90th percentiles of per-episode values (m) over the episodes that have one
    (NaN marks none: an episode that ended before its second half has no tracking error), and
    how many had one."""
    x = x.double()
    x = x[~torch.isnan(x)]
    if len(x) == 0:
        return {"p10": float("nan"), "median": float("nan"), "p90": float("nan"), "episodes": 0}
    q = torch.quantile(x, torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)).tolist()
    return {"p10": q[0], "median": q[1], "p90": q[2], "episodes": int(len(x))}


class _StepLog:
    """What eval keeps of each control step (run_first_episodes' on_step, before the env step):
    the progress bar, the video recorder's copy, the bodies' positions (for tracks_out), and per
    species the wing commands and the body motion of the sub-environments still in their first
    episode."""

    def __init__(self, env, bar, recorder, keep_positions: bool, keep_references: bool = False):
        self.env, self.bar, self.recorder = env, bar, recorder
        names = env.species_names()
        self.kinds = sorted(set(names))
        self.species_of = torch.tensor([self.kinds.index(s) for s in names])
        self.amp, self.freq = {s: [] for s in self.kinds}, {s: [] for s in self.kinds}
        self.motion = BodyMotion(env.num_envs)
        self.positions = [] if keep_positions else None
        self.references = [] if keep_positions and keep_references else None

    def __call__(self, k, action, flying):
        env, bar, recorder, n = self.env, self.bar, self.recorder, self.env.num_envs
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"episodes done {n - int(flying.sum())}/{n}", refresh=False)
        if recorder is not None and bool(flying[:recorder.episodes].any()):  # until its episodes end
            recorder.observe(env)
        if self.positions is not None:
            self.positions.append(env.body_positions_m().detach().double().cpu().numpy().copy())
        if self.references is not None:
            self.references.append(env.target_m().detach().double().cpu().numpy().copy())
        commands = env.wing_commands(action)
        if commands is None:
            return
        amp, freq = commands[0].cpu(), commands[1].cpu()
        for j, s in enumerate(self.kinds):
            sel = flying & (self.species_of == j)
            self.amp[s].append(amp[sel].flatten())
            self.freq[s].append(freq[sel].flatten())
        self.motion.observe(env.sim, flying)

    def kinematics(self) -> tuple[dict, dict]:
        """({species: commanded amplitude and frequency, mean and SD, next to the measured ones},
        {species: body motion summary}) of the species flown (none without a simulator)."""
        kinematics, motion = {}, {}
        for sp in self.env.sim.species if self.env.sim is not None else ():
            if not self.amp.get(sp.name):
                continue
            a_m, a_sd = _mean_sd(torch.cat(self.amp[sp.name]))
            f_m, f_sd = _mean_sd(torch.cat(self.freq[sp.name]))
            st = sp.statistics
            kinematics[sp.name] = {
                "amplitude_mean_deg": a_m, "amplitude_sd_deg": a_sd, "frequency_mean_hz": f_m,
                "frequency_sd_hz": f_sd, "measured_amplitude_mean_deg": st["amplitude_mean_deg"],
                "measured_amplitude_sd_deg": st["amplitude_sd_deg"],
                "measured_frequency_mean_hz": st["frequency_mean_hz"],
                "measured_frequency_sd_hz": st["frequency_sd_hz"]}
            motion[sp.name] = self.motion.summary(self.species_of == self.kinds.index(sp.name))
        return kinematics, motion


def _outcomes(cat: dict, env, rw, ended: torch.Tensor) -> dict:
    """The figures of the first episodes' records `cat` (those that ended): rates, time to goal,
    closest approach, tracking error, returns (under the learned and the initial weights), length."""
    ret0 = weighted_reward(cat["terms"], rw.w0, rw.signs) if tuple(rw.names) == tuple(env.reward_names) \
        else torch.full_like(cat["return"], float("nan"))
    ttg = cat["time_to_goal_s"][cat["success"]]
    lengths_m = env.body_length_m().cpu()[ended]
    return {"success_rate": float(cat["success"].double().mean()),
            "collision_rate": float(cat["collision"].double().mean()),
            "insect_collision_rate": float(cat["insect_collision"].double().mean()),
            "termination_rate": float(cat["terminated"].double().mean()),
            "time_to_goal_s": float(ttg.mean()) if len(ttg) else float("nan"),
            "closest_approach_m": _quantiles(cat["closest_m"]),
            "tracking_error_body_lengths": _quantiles(cat["track_error_m"] / lengths_m),
            "mean_return": float(cat["return"].mean()), "mean_return_initial_weights": float(ret0.mean()),
            "mean_length_steps": float(cat["length"].double().mean()),
            "rms_error_body_lengths": _quantiles(cat["rms_error_m"] / lengths_m),
            **({"recovery": recovery_summary(cat)} if "push_axis" in cat else {})}


TRACK_EVAL_OPTIONS = {"track_order": "in_order", "track_start": "beginning"}
"""The `track` task's references under `eval`: each from its beginning, sub-environment i flying
reference i mod R (so R episodes fly every reference once), unless the overrides set them."""


def _held_out_order(path, task, overrides: dict) -> dict:
    """The overrides with TRACK_EVAL_OPTIONS under the user's task options where the task is `track`."""
    data = ckpt.load(path)
    name = task or data["env"].get("task") or data.get("task")
    if name != "track":
        return overrides
    given = overrides.get("task_options") or {}
    return {**overrides, "task_options": {**TRACK_EVAL_OPTIONS, **given}}


def _without_residual(overrides: dict, controller: str | None) -> dict:
    """The env overrides with a named controller: a residual policy's env (`action.residual`) is
    flown with its base controller off, so that the controller commands the wings itself, not as
    a correction on top of the base."""
    if controller is None:
        return overrides
    return {**overrides, "action": {**(overrides.get("action") or {}), "residual": ""}}


CONTROLLERS = ("tracking", "hold", "trim")
"""The non-learned controllers `evaluate(controller=...)` flies (rl/baselines)."""


def _controller(name: str, env):
    from taichi_insect.rl.baselines import ConstantTrim, HoldController, TrackingController

    if name not in CONTROLLERS:
        raise ValueError(f"controller {name!r} unknown; allowed: {', '.join(CONTROLLERS)}")
    return {"tracking": TrackingController, "hold": HoldController, "trim": ConstantTrim}[name](env)


def _actor(path, env, data: dict, controller: str | None):
    """(what flies, the reward weights it is scored with): the checkpoint's policy, or the named
    controller with the checkpoint's weights (its network unbuilt: the controller may fly other
    actions than the policy, as `hold` flies `steering`)."""
    if controller is None:
        policy = Policy.load(path, env, data)
        return policy, policy.reward_weights
    return _controller(controller, env), saved_reward_weights(path, data)


def evaluate(path, episodes: int = 64, seed: int = 12345, task: str | None = None,
             stochastic: bool = False, tracks_out=None, allow_species_mismatch: bool = False,
             progress: bool = False, recorder=None, controller: str | None = None, **overrides) -> dict:
    """Metrics of K episodes. stochastic: sample the policy's Gaussian (as in training and in
    the training curve's success rate) instead of taking its mean. tracks_out: a CSV path for
    the flights of the K episodes (obj_id, time_s, x_m, y_m, z_m at the control steps, world
    frame), the input `fidelity --candidate` reads. allow_species_mismatch: fly the policy on
    species other than its own (checkpoint.check_species), with a warning, instead of refusing.
    progress: a bar over the control steps flown. recorder: an episode_video.EpisodeRecorder that
    copies the first episodes for a video (it reads the env only: the metrics do not change).
    controller: fly a non-learned controller (CONTROLLERS: "tracking", the hand-written cascade of
    rl/baselines; "hold", that cascade holding the reference heading too; "trim", the constant
    trim) in the checkpoint's env (_without_residual), scored the same way (under the checkpoint's
    reward weights, without building its network: the env may fly other actions, as `hold` flies
    `steering`): the floor the policy must beat."""
    t0 = time.perf_counter()
    overrides = _without_residual(_held_out_order(path, task, overrides), controller)
    env, data = load_env(path, task, allow_species_mismatch=allow_species_mismatch, num_envs=int(episodes),
                         seed=int(seed), **overrides)
    actor, rw = _actor(path, env, data, controller)
    if tuple(rw.names) == tuple(env.reward_names):
        env.set_reward_weights(rw.weights().detach())
    env.reset(seed=int(seed), options={"randomize_clocks": False})
    steps = int(env.max_steps.max()) + 2
    bar = progress_bar(steps, "eval", enabled=progress, unit="step")
    tracking = StepErrors(env) if getattr(env.task, "name", None) == "track" else None
    log = _StepLog(env, bar, recorder, tracks_out is not None, tracking is not None)
    references = env.episode_reference.cpu().numpy().copy() if tracking is not None else None
    try:
        run = run_first_episodes(env, actor, steps, stochastic=stochastic, seed=seed, on_step=log,
                                 on_after=tracking)
        if bar is not None:  # every first episode over: the bar ends full, at the steps flown
            bar.total = bar.n
            bar.set_postfix_str(f"episodes done {int(run.ended.sum())}/{env.num_envs}")
    finally:
        close(bar)
    if recorder is not None:
        recorder.finish(env, run)
    cat = {k: v[run.ended] for k, v in run.records.items()}
    if env.sim is not None:
        idx = torch.nonzero(run.ended).flatten()
        log.motion.end_episodes(idx, cat["length"], env.control_period_s().cpu()[idx])
    kinematics, motion = log.kinematics()
    out = {"checkpoint": str(ckpt.resolve(path)), "task": env.task.name, "episodes": int(len(cat["return"])),
           "iteration": int(data["iteration"]), "global_step": int(data["global_step"]), "seed": int(seed),
           "stochastic": bool(stochastic), "controller": controller or "policy",
           **_outcomes(cat, env, rw, run.ended),
           "reward_weights": rw.as_dict(), "kinematics": kinematics, "policy_actions": dict(run.actions)}
    if motion:
        out["body_motion"] = motion
    if tracking is not None:
        out["tracking"] = tracking_summary(env, run, tracking, references)
    if tracks_out is not None:
        period = env.control_period_s().cpu().numpy()
        out["tracks_out"] = write_tracks(tracks_out, log.positions, run.ended_at.numpy(), period)
        if log.references is not None:  # the references its episodes followed, paired by obj_id
            out["reference_tracks_out"] = write_tracks(fidelity.reference_path(tracks_out), log.references,
                                                       run.ended_at.numpy(), period)
    out["wall_s"] = time.perf_counter() - t0
    return out


def write_tracks(path, positions, ended_at, period_s) -> str:
    """Write the first episodes' flights (positions: one (N, 3) m array per control step, taken
    before the step) as a track CSV, atomically; an insect's track ends at its episode's end."""
    pos = np.stack(positions)
    rows = ["obj_id,time_s,x_m,y_m,z_m"]
    for i in range(pos.shape[1]):
        steps = len(pos) if ended_at[i] < 0 else min(int(ended_at[i]), len(pos))
        for k in range(steps):
            x, y, z = pos[k, i]
            rows.append(f"{i},{k * period_s[i]:.6f},{x:.7g},{y:.7g},{z:.7g}")
    return str(write_text(path, "\n".join(rows) + "\n"))
