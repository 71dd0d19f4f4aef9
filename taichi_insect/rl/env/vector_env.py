"""`InsectVectorEnv`: N insects in one scene as a gymnasium 1.x VectorEnv on torch tensors.

One `step` = apply actions -> physics (one Taichi launch for the control interval) ->
collisions -> camera -> observations -> rewards -> dones -> same-step reset by mask.
Observations, rewards and flags are torch tensors on the simulator's device, written in
place (the same storage every step); no Python loop over insects.

Observation (dict):
- "state" (N, 19) float32: displacement to the target in the body frame (3, m; its length
  capped at `target_observation_max_m`, the direction kept, so that a far goal reads as
  a waypoint at that distance), body
  roll, pitch (nose up), yaw (3, rad), velocity in the body frame (3, m/s), mean
  acceleration over the last control interval in the body frame (3, m/s^2), angular
  velocity (3, body, rad/s), current commands A_l, A_r, f_l, f_r mapped to [-1, 1] (4).
  With `paper_state` only the first 12 (the paper's (d, b, v, a)). With `observe_phase`,
  then cos and sin of 2 pi x the left and the right wingbeat phase (4). With `observe_time`,
  then the fraction of the episode left, 1 - step / time limit (1). With
  `observe_target_velocity`, then the target's velocity in the body frame (3, m/s).
- "depth" (N, 1, H, W) float32 in [0, 1] (1 = nothing within range), when vision is on.
Action (N, 4) in [-1, 1]: A_l, A_r, f_l, f_r mapped linearly onto the species' allowed
amplitude and frequency ranges (glide: frequency from 0, the wings may stop); latched at
each side's next wingbeat and blended by Eq 2. With `action_set="extended"` (N, 6): plus
the stroke-mean offsets o_l, o_r mapped to +/- stroke_offset_range_deg (the state then
also carries the two current offset commands: 21 values). With `action_set="symmetric"`
(N, 6): the same six commands as (mean, half-difference) pairs (A, dA, f, df, o, do), each
side's action being mean +/- asymmetry_range x half-difference (then clipped to [-1, 1]), so
the two sides can differ by at most 2 x asymmetry_range of the range. Out-of-range actions are clipped and
non-finite ones replaced by the trim command; both are counted in `info`.
Reward: the env's own, sum_i sign_i w_i r_i over the terms `EnvConfig.rewards` names
(rewards.py), its per-step terms clipped to +-reward_clip; the raw terms (N, K) in
info["reward_terms"].
Termination: collision with an obstacle or the ground, leaving the scene bounds, or
divergence (non-finite state, |v| > max_speed_m_s, |w| > max_rate_rad_s: counted); with
`end_at_target`, also the first step within the reach radius (an arrival, info["arrived"]);
truncation: the task's time limit. The task (tasks.py) owns spawn, targets, limit, scene,
vision and success.
"""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector.utils import batch_space

from taichi_insect.kernels import layout as L
from taichi_insect.physics.kinematics import AMP_CMD, FREQ_CMD, OFF_CMD, PHASE
from taichi_insect.physics.simulator import Simulator
from taichi_insect.physics.species import species_for_physics
from taichi_insect.rl.env import hashing, rewards, tasks
from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.env_base import FlightVectorEnv

STATE_DIM, PAPER_STATE_DIM = 19, 12
_SIM_TENSORS = ("state", "wingbeat", "diag", "time", "free", "external")
_ENV_TENSORS = ("targets", "steps", "episode", "seeds", "prev_vel", "prev_omega", "accel", "omega_dot",
                "weights", "reached")
# the action components of each action set, in order (see the module docstring)
ACTION_NAMES = {"paper": ("A_l", "A_r", "f_l", "f_r"),
                "extended": ("A_l", "A_r", "f_l", "f_r", "o_l", "o_r"),
                "symmetric": ("A", "dA", "f", "df", "o", "do")}


@functools.lru_cache(maxsize=None)
def trim_command(species_path: str, model: str, kinematics: str,
                 dynamics: str = "coupled", speed_m_s: float = 0.0) -> tuple[float, float, float | None]:
    """(frequency Hz, stroke-mean offset rad, body pitch rad or None) that hold the species'
    weight (cached), in hover or in steady level flight at speed_m_s. With the coupled dynamics
    (physics v2) and the Fourier wingbeat, the full trim (trim.solve: cycle-mean Fx = 0, Fz = W
    and pitching moment 0 together); otherwise the tethered hover frequency at the species'
    flight pitch with no offset (the first milestone's start, which the v1 policies were
    trained from), whatever the speed."""
    from taichi_insect.physics import plausibility, trim

    if dynamics == "coupled" and kinematics == "fourier":
        res = trim.solve(species_path, speed_m_s=speed_m_s, model=model)
        if res["converged"]:
            return (res["frequency_hz"], math.radians(res["stroke_offset_deg"]),
                    math.radians(res["body_pitch_deg"]))
    f, _, _ = plausibility.trim_frequency(species_path, model, kinematics, dynamics=dynamics)
    return f, 0.0, None


def euler_angles(q: torch.Tensor) -> torch.Tensor:
    """(N, 3) roll, pitch (nose up), yaw from (N, 4) quaternions (w, x, y, z)."""
    w, x, y, z = q.unbind(-1)
    pitch = torch.asin(torch.clamp(2 * (x * z - w * y), -1.0, 1.0))
    roll = torch.atan2(2 * (y * z + w * x), 1 - 2 * (x * x + y * y))
    yaw = torch.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return torch.stack([roll, pitch, yaw], -1)


def rotation_matrices(q: torch.Tensor) -> torch.Tensor:
    """(N, 3, 3) body->world rotation matrices R(q) of (N, 4) quaternions (w, x, y, z)."""
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def rotate_into_body(q: torch.Tensor, v: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
    """R(q)^T v for (N, 4) quaternions and (N, 3) world vectors; r: R(q) when already built
    (rotation_matrices(q)), to rotate several vectors by one build."""
    return torch.einsum("nji,nj->ni", rotation_matrices(q) if r is None else r, v)


def check_seed(seed, num_envs: int = 1) -> int:
    """A seed as an int in [0, 2^63 - num_envs) (sub-environment i gets seed + i), else a
    ValueError naming what is allowed (bools, floats, strings and NaN are refused)."""
    ok = isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_))
    if not ok or not 0 <= int(seed) < 2**63 - num_envs:
        raise ValueError(f"seed must be an integer in [0, 2^63 - num_envs) = [0, {2**63 - num_envs}); "
                         f"got {seed!r}")
    return int(seed)


class InsectVectorEnv(FlightVectorEnv):
    """See the module docstring. `config`: EnvConfig; overrides: its fields."""

    def __init__(self, config: EnvConfig | None = None, **overrides):
        from taichi_insect.scenes.scene import load_scene

        cfg = (config or EnvConfig()).replace(**overrides) if overrides else (config or EnvConfig())
        self.config = cfg
        self.task = tasks.get(cfg.task)
        self.observes_time = cfg.observe_time
        n = cfg.num_envs
        self.num_envs = n
        keys = list(cfg.species)
        names = [species_for_physics(s, cfg.physics) for s in keys]
        self.species_index = np.arange(n) % len(names)
        beats = [cfg.control_wingbeats.get(s, 2.0) for s in keys]
        latches = [cfg.latches_per_wingbeat.get(s, 1) for s in keys]
        self.sim = Simulator(names, self.species_index, model=cfg.model, kinematics=cfg.kinematics,
                             control_wingbeats=beats, latches_per_wingbeat=latches, dynamics=cfg.dynamics)
        self.device, self.sim_dtype = self.sim.device, self.sim.dtype
        self.scene = load_scene(cfg.scene_name)
        sp = self.sim.species
        idx = torch.as_tensor(self.species_index, device=self.device)
        kw = dict(device=self.device, dtype=torch.float64)

        def per_env(values):
            return torch.tensor(values, **kw)[idx]

        # action mapping (N, 2) per quantity
        amp_lo = per_env([s.amplitude_range_rad[0] for s in sp])
        amp_hi = per_env([s.amplitude_range_rad[1] for s in sp])
        f_lo = per_env([0.0 if self.task.wings_may_stop else s.frequency_range_hz[0] for s in sp])
        f_hi = per_env([s.frequency_range_hz[1] for s in sp])
        self.amp_lo, self.amp_span = amp_lo[:, None], (amp_hi - amp_lo)[:, None]
        self.f_lo, self.f_span = f_lo[:, None], (f_hi - f_lo)[:, None]
        trims = [trim_command(s.path, cfg.model, cfg.kinematics, cfg.dynamics) for s in sp]

        def in_range_hz(f, s):  # a frequency clamped to species s's range
            return min(max(f, s.frequency_range_hz[0]), s.frequency_range_hz[1])

        trim_f = per_env([in_range_hz(t[0], s) for t, s in zip(trims, sp)])
        # a trim frequency outside the species' range is clamped to it; the amplitude then keeps
        # the product f x A of the trim (the force scales with the square of the wing speed), so
        # that a fresh policy still starts near hover
        trim_a = per_env([s.baseline_amplitude_rad * t[0] / in_range_hz(t[0], s) for t, s in zip(trims, sp)])
        self.trim_action = torch.stack([2 * (trim_a - amp_lo) / (amp_hi - amp_lo) - 1] * 2
                                       + [2 * (trim_f - f_lo) / (f_hi - f_lo) - 1] * 2, -1)
        self.trim_action = torch.clamp(self.trim_action, -1.0, 1.0)
        self.extended = cfg.action_set in ("extended", "symmetric")
        self.symmetric = cfg.action_set == "symmetric"
        self.action_names = ACTION_NAMES[cfg.action_set]
        self.n_actions = len(self.action_names)
        self.offset_range = math.radians(cfg.stroke_offset_range_deg)
        if self.extended:  # the trim's stroke-mean offset, within the commandable range
            off = per_env([t[1] for t in trims]) / max(self.offset_range, 1e-12)
            self.trim_action = torch.cat([self.trim_action, off.clamp(-1.0, 1.0)[:, None].expand(n, 2)], -1)
        # spawn: at rest with the hover trim's body pitch where solved (else the species' flight
        # pitch), or, with spawn_speed_m_s, in level flight along the heading at the trim of that
        # speed (its pitch, and its frequency within the species' range, on both sides)
        spawn_v = [float(cfg.spawn_speed_m_s.get(key, 0.0)) for key in keys]
        spawn_trims = [t if v == 0 else trim_command(s.path, cfg.model, cfg.kinematics, cfg.dynamics, v)
                       for t, s, v in zip(trims, sp, spawn_v)]
        self.spawn_pitch = np.array([s.body_pitch_rad if t[2] is None else t[2]
                                     for t, s in zip(spawn_trims, sp)])[self.species_index]
        self.spawn_speed = np.array(spawn_v)[self.species_index]
        self.spawn_frequency = np.array([in_range_hz(t[0], s) if v > 0 else s.baseline_frequency_hz
                                         for t, s, v in zip(spawn_trims, sp, spawn_v)])[self.species_index]
        if self.symmetric:  # (mean, half-difference) of each per-side pair; trim is symmetric
            self.trim_action[:, 1::2] = 0.0
        # statistics of Eqs 14-15
        self.stats = {
            "mu_A": per_env([s.statistics["amplitude_mean_deg"] for s in sp]),
            "sd_A": per_env([s.statistics["amplitude_sd_deg"] for s in sp]),
            "mu_f": per_env([s.statistics["frequency_mean_hz"] for s in sp]),
            "sd_f": per_env([s.statistics["frequency_sd_hz"] for s in sp]),
            "v_min": per_env([s.statistics["speed_range_m_s"][0] for s in sp]),
            "v_max": per_env([s.statistics["speed_range_m_s"][1] for s in sp]),
            "a_min": per_env([s.statistics["acceleration_range_m_s2"][0] for s in sp]),
            "a_max": per_env([s.statistics["acceleration_range_m_s2"][1] for s in sp]),
        }
        self.period = self.sim.control_period.clone()
        period_np = self.period.cpu().numpy()
        limit = np.array([cfg.episode_seconds.get(s, 2.0) for s in keys])[self.species_index]
        v_max = np.array([s.statistics["speed_range_m_s"][1] for s in sp])[self.species_index]
        limit = self.task.episode_limit_s(limit, self.scene, v_max)
        self.max_steps = torch.as_tensor(np.maximum(1, np.round(limit / period_np)).astype(np.int64),
                                         device=self.device)
        self.t_max = int(self.max_steps.max())
        self.speeds = np.array([tasks.cruise_speed(s) for s in sp])[self.species_index]
        self.task_data = self.task.prepare(cfg, sp)
        self._species_names = [sp[k].name for k in self.species_index]
        self.body_length = per_env([s.body_length_m for s in sp])
        self.reach_radius = tasks.REACH_RADIUS_BODY_LENGTHS * self.body_length
        self.approach_floor = cfg.approach_floor_body_lengths * self.body_length
        # sensors
        self.camera = self.collider = None
        from taichi_insect.scenes.camera import DepthCamera, SceneArrays
        from taichi_insect.scenes.collision import SceneCollider

        arrays = SceneArrays(self.scene)
        fine = cfg.goal_fine_delta_body_lengths
        self.goal_fine_delta = None if fine <= 0 else torch.as_tensor(
            fine * np.array([s.body_length_m for s in sp])[self.species_index], device=self.device)
        mounts = np.array([[s.body_length_m / 2, 0.0, 0.0] for s in sp])[self.species_index]
        semi = np.array([[s.body_length_m / 2, s.body_width_m / 2, s.body_depth_m / 2] for s in sp])
        self.collider = SceneCollider(self.scene, semi[self.species_index], n, scene_arrays=arrays)
        if cfg.vision_on:
            self.camera = DepthCamera(self.scene, n, resolution=cfg.image_size, fov_deg=cfg.fov_deg,
                                      range_m=cfg.depth_range_m, nearest=cfg.nearest_obstacles,
                                      mount_m=mounts, scene_arrays=arrays)
        # spaces
        dim = PAPER_STATE_DIM if cfg.paper_state else STATE_DIM + (2 if self.extended else 0)
        dim += 4 if cfg.observe_phase else 0
        dim += 1 if cfg.observe_time else 0
        dim += 3 if cfg.observe_target_velocity else 0
        spaces = {"state": gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)}
        if self.camera is not None:
            h = cfg.image_size
            spaces["depth"] = gym.spaces.Box(0.0, 1.0, (1, h, h), np.float32)
        self.single_observation_space = gym.spaces.Dict(spaces)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (self.n_actions,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        # buffers (stable storage)
        f32 = dict(device=self.device, dtype=torch.float32)
        self.obs = {"state": torch.zeros(n, dim, **f32)}
        if self.camera is not None:
            self.obs["depth"] = self.camera.depth
        self.rewards = torch.zeros(n, **f32)
        self.terminated = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.truncated = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.reward_names = rewards.term_names(cfg.rewards)
        self.reward_signs = torch.tensor(rewards.signs_of(self.reward_names), **kw)
        clipped = rewards.clipped_of(self.reward_names)
        self.reward_clipped = torch.tensor(clipped, device=self.device)
        self.reward_paid_once = not all(clipped)  # a host-side flag: no device sync per step
        self.terms = torch.zeros(n, len(self.reward_names), **f32)
        self.weights = torch.tensor([cfg.rewards[k] for k in self.reward_names], **f32)
        self.reached = torch.zeros(n, dtype=torch.bool, device=self.device)
        self.targets = torch.zeros(n, self.t_max + 1, 3, **kw)
        self.steps = torch.zeros(n, dtype=torch.int64, device=self.device)
        self.episode = torch.zeros(n, dtype=torch.int64, device=self.device)
        self.seeds = torch.arange(n, dtype=torch.int64, device=self.device) + cfg.seed
        self.prev_vel = torch.zeros(n, 3, **kw)
        self.prev_omega = torch.zeros(n, 3, **kw)
        self.accel = torch.zeros(n, 3, **kw)
        self.omega_dot = torch.zeros(n, 3, **kw)
        self.has_reset = False
        self.counts = {"clipped_actions": 0, "nonfinite_actions": 0, "diverged": 0, "collisions": 0,
                       "out_of_bounds": 0, "episodes": 0}
        self.final_obs = {k: torch.zeros_like(v) for k, v in self.obs.items()}

    # ------------------------------------------------------------------ resets
    def _reset_envs(self, mask: torch.Tensor, clock_offset: bool = False):
        idx = torch.nonzero(mask).flatten()
        if len(idx) == 0:
            return
        u = hashing.uniform(self.seeds[idx], self.episode[idx], 8).cpu().numpy()
        spawn_boxes = self.scene.spawns if len(self.scene.spawns) else \
            np.stack([[self.scene.bounds_min, self.scene.bounds_max]])
        pick = np.minimum((u[:, 4] * len(spawn_boxes)).astype(int), len(spawn_boxes) - 1)
        lo, hi = spawn_boxes[pick, 0], spawn_boxes[pick, 1]
        start = lo + u[:, 5:8] * (hi - lo) + np.array([0.0, 0.0, self.task.start_height_m])
        yaw = (u[:, 3] - 0.5) * 0.5 if self.task.random_yaw else np.zeros(len(idx))
        sel = idx.cpu().numpy()
        period = self.period.cpu().numpy()[sel]
        times = np.arange(self.t_max + 1)[None] * period[:, None]
        tgt = self.task.targets(start, times, self.speeds[sel], u, self.scene, self.config, self.task_data,
                                [self._species_names[i] for i in sel])
        pos, yw = np.zeros((self.num_envs, 3)), np.zeros(self.num_envs)
        pos[sel], yw[sel] = start, yaw
        phase = np.zeros(self.num_envs)
        phase[sel] = u[:, 2]
        velocity = np.zeros((self.num_envs, 3))
        v0 = self.spawn_speed[sel]
        velocity[sel] = np.stack([v0 * np.cos(yaw), v0 * np.sin(yaw), np.zeros_like(v0)], 1)
        self.sim.reset(mask=mask, position=pos, pitch=self.spawn_pitch, yaw=yw, phase=phase,
                       velocity=velocity, frequency=np.repeat(self.spawn_frequency[:, None], 2, 1))
        self.targets[idx] = torch.as_tensor(tgt, dtype=self.targets.dtype, device=self.device)
        if clock_offset:  # desynchronise the first episodes
            self.steps[idx] = torch.as_tensor((u[:, 0] * self.max_steps[idx].cpu().numpy() * 0.5)
                                              .astype(np.int64), device=self.device)
        else:
            self.steps[idx] = 0
        self.prev_vel[idx] = self.sim.velocity[idx].double()
        self.prev_omega[idx] = self.sim.angular_velocity[idx].double()
        self.accel[idx] = 0.0
        self.omega_dot[idx] = 0.0
        self.reached[idx] = False
        self.episode[idx] += 1

    def reset(self, *, seed=None, options=None):
        """Reset all sub-environments (or options["reset_mask"]); seed i = seed + i."""
        if seed is not None:
            seed = check_seed(seed, self.num_envs)
            self.seeds = torch.arange(self.num_envs, dtype=torch.int64, device=self.device) + seed
            self.episode.zero_()
        self.has_reset = True
        mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        if options and "reset_mask" in options:
            mask = torch.as_tensor(options["reset_mask"], device=self.device)
            if mask.dtype != torch.bool or tuple(mask.shape) != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must be a bool tensor of shape ({self.num_envs},); "
                                 f"got {mask.dtype} {tuple(mask.shape)}")
        self._reset_envs(mask, clock_offset=bool(options and options.get("randomize_clocks", True))
                         if options else True)
        self._observe()
        return self.obs, {}

    # ------------------------------------------------------------------ step pieces
    def commands(self, a: torch.Tensor):
        """Wing commands of actions a (N, 4 or 6) in [-1, 1], float64: amplitude (N, 2) rad,
        frequency (N, 2) Hz, stroke-mean offset (N, 2) rad (None with the paper's actions)."""
        if self.symmetric:
            a = self.per_side_actions(a)
        amp = self.amp_lo + (a[:, :2] + 1) * 0.5 * self.amp_span
        freq = self.f_lo + (a[:, 2:4] + 1) * 0.5 * self.f_span
        offset = a[:, 4:6] * self.offset_range if self.extended else None
        return amp, freq, offset

    def per_side_actions(self, a: torch.Tensor) -> torch.Tensor:
        """Symmetric actions (N, 6) (A, dA, f, df, o, do) -> per-side (A_l, A_r, f_l, f_r, o_l, o_r),
        mean +/- asymmetry_range x half-difference, clipped to [-1, 1]."""
        mean, half = a[:, 0::2], a[:, 1::2] * self.config.asymmetry_range
        return torch.stack([mean + half, mean - half], -1).reshape(a.shape).clamp(-1.0, 1.0)

    def check_actions(self, actions) -> torch.Tensor:
        """The env's action contract (like gymnasium's checks for single envs): a real floating
        tensor or array of shape (num_envs, n_actions) on the env's device; anything else
        raises a ValueError or TypeError naming what is allowed. A tensor that requires grad
        is detached (the env never joins an autograd graph). Returns the actions, float64."""
        want = (self.num_envs, self.n_actions)
        if isinstance(actions, np.ndarray):
            if not np.issubdtype(actions.dtype, np.floating):
                raise TypeError(f"actions must be real floating point (float16/32/64); got numpy "
                                f"{actions.dtype}")
            actions = torch.from_numpy(np.ascontiguousarray(actions))
        if not isinstance(actions, torch.Tensor):
            raise TypeError(f"actions must be a torch tensor or numpy array of shape {want}; got "
                            f"{type(actions).__name__}")
        if not actions.dtype.is_floating_point:
            raise TypeError(f"actions must be real floating point (float16/32/64); got {actions.dtype}")
        if tuple(actions.shape) != want:
            raise ValueError(f"actions must have shape {want} (num_envs, n_actions: "
                             f"{', '.join(self.action_names)}); got {tuple(actions.shape)}")
        if actions.device.type != self.device.type:
            raise ValueError(f"actions are on device {actions.device}; this env runs on {self.device}")
        return actions.detach().to(torch.float64)

    def _apply_actions(self, actions) -> torch.Tensor:
        if not self.has_reset:
            raise RuntimeError("step() before reset(): call env.reset(seed=...) first")
        a = self.check_actions(actions)
        bad = ~torch.isfinite(a).all(-1)
        self.counts["nonfinite_actions"] += int(bad.sum())
        a = torch.where(bad[:, None], self.trim_action, a)
        clipped = (a.abs() > 1.0).any(-1)
        self.counts["clipped_actions"] += int(clipped.sum())
        a = a.clamp(-1.0, 1.0)
        amp, freq, offset = self.commands(a)
        self.sim.set_commands(amp.to(self.sim_dtype), freq.to(self.sim_dtype),
                              None if offset is None else offset.to(self.sim_dtype))
        return a

    def _dynamics_estimates(self):
        v = self.sim.velocity.double()
        w = self.sim.angular_velocity.double()
        dt = self.period[:, None]
        self.accel = (v - self.prev_vel) / dt
        self.omega_dot = (w - self.prev_omega) / dt
        self.prev_vel, self.prev_omega = v.clone(), w.clone()

    def distance_m(self) -> torch.Tensor:
        """(N,) float64 m: each insect's distance to its current target (|d| of Eq 13), for the
        current observation (after any reset)."""
        return (self._target() - self.sim.position.double()).norm(dim=-1)

    def time_left(self) -> torch.Tensor:
        """(N,) float64: the fraction of each insect's episode left, 1 - step / time limit."""
        return (1.0 - self.steps.double() / self.max_steps.double()).clamp(0.0, 1.0)

    def top_speed_step_m(self) -> torch.Tensor:
        """(N,) float64 m: one control period's travel at the species' top speed (the upper end
        of its measured speed range); the unit of the trainer's progress reward."""
        return (self.stats["v_max"] * self.period).double()

    def target_velocity(self) -> torch.Tensor:
        """(N, 3) float64 world m/s: the target's velocity over the control interval ahead,
        (target at step k + 1 - target at k) / period (the last interval's at the time limit;
        zero for a fixed target)."""
        k = torch.clamp(self.steps, max=self.t_max - 1)
        rows = torch.arange(self.num_envs, device=self.device)
        return (self.targets[rows, k + 1] - self.targets[rows, k]) / self.period.double()[:, None]

    def target_m(self) -> torch.Tensor:
        """(N, 3) float64 world m: each insect's current target (after any reset)."""
        return self._target()

    def _target(self) -> torch.Tensor:
        k = torch.clamp(self.steps, max=self.t_max)
        return self.targets[torch.arange(self.num_envs, device=self.device), k]

    def _observe(self, render_mask=None):
        """The observation of every insect; the depth camera renders only `render_mask` (N,)
        bool when given (the others' images are still current)."""
        q = self.sim.quaternion.double()
        r = rotation_matrices(q)
        d = rotate_into_body(q, self._target() - self.sim.position.double(), r)
        cap = self.config.target_observation_max_m
        if cap > 0:
            d = d * torch.clamp(cap / d.norm(dim=-1, keepdim=True).clamp(min=1e-12), max=1.0)
        parts = [d, euler_angles(q), rotate_into_body(q, self.sim.velocity.double(), r),
                 rotate_into_body(q, self.accel, r)]
        if not self.config.paper_state:
            wb = self.sim.wingbeat.double()
            cmd_a = 2 * (wb[..., AMP_CMD] - self.amp_lo) / self.amp_span - 1
            cmd_f = 2 * (wb[..., FREQ_CMD] - self.f_lo) / self.f_span - 1
            parts += [self.sim.angular_velocity.double(), cmd_a, cmd_f]
            if self.extended:
                parts.append(wb[..., OFF_CMD] / self.offset_range)
        if self.config.observe_phase:
            angle = 2 * math.pi * self.sim.wingbeat[..., PHASE].double()
            parts += [torch.cos(angle), torch.sin(angle)]
        if self.config.observe_time:
            parts.append(self.time_left()[:, None])
        if self.config.observe_target_velocity:
            parts.append(rotate_into_body(q, self.target_velocity(), r))
        state = torch.cat(parts, -1)
        self.obs["state"].copy_(torch.nan_to_num(state, nan=0.0, posinf=0.0, neginf=0.0))
        if self.camera is not None:
            self.camera.render_pose(self.sim.state, mask=render_mask)

    def _diverged(self) -> torch.Tensor:
        st = self.sim.state
        bad = ~torch.isfinite(st).all(-1)
        bad |= self.sim.velocity.norm(dim=-1) > self.config.max_speed_m_s
        bad |= self.sim.angular_velocity.norm(dim=-1) > self.config.max_rate_rad_s
        return bad

    # ------------------------------------------------------------------ the step
    def step(self, actions):
        distance_before = self.distance_m()
        q_before = self.sim.quaternion.double().clone()
        self._apply_actions(actions)
        self.sim.advance()
        self.steps += 1
        self._dynamics_estimates()
        diverged = self._diverged()
        if bool(diverged.any()):  # keep the batch finite: park diverged insects at the origin
            self.sim.state[diverged] = torch.nan_to_num(self.sim.state[diverged], nan=0.0) * 0.0
            self.sim.state[diverged, L.QW] = 1.0
        contacts = self.collider.check_pose(self.sim.state)
        self._observe()
        term = contacts.contact | contacts.out_of_bounds | diverged
        d = self._target() - self.sim.position.double()
        distance = d.norm(dim=-1)
        held = self.reached.clone()  # arrived at an earlier step
        first_reach = ~self.reached & (distance < self.reach_radius)
        self.reached |= first_reach
        self._reward(d, distance_before, distance, q_before, term, first_reach, held, diverged)
        arrived = first_reach & ~term if self.config.end_at_target else torch.zeros_like(term)
        term = term | arrived
        self.terminated.copy_(term)
        self.truncated.copy_((self.steps >= self.max_steps) & ~term)
        done = self.terminated | self.truncated
        self.counts["diverged"] += int(diverged.sum())
        self.counts["collisions"] += int((contacts.contact & ~diverged).sum())
        self.counts["out_of_bounds"] += int((contacts.out_of_bounds & ~diverged).sum())
        info = {"reward_terms": self.terms, "counts": dict(self.counts), "diverged": diverged,
                "collision": contacts.contact, "distance_m": distance.float(), "arrived": arrived}
        if bool(done.any()):
            self.counts["episodes"] += int(done.sum())
            for k, v in self.obs.items():
                self.final_obs[k].copy_(v)
            info["final_obs"] = self.final_obs
            info["_final_obs"] = done.clone()
            self._reset_envs(done)
            self._observe(render_mask=done)
        return self.obs, self.rewards, self.terminated, self.truncated, info

    def _reward(self, d, distance_before, distance, q_before, terminated, first_reach, held, diverged):
        """The raw terms of the config's rewards (zero for diverged insects) and their weighted,
        clipped total, into self.terms and self.rewards."""
        near_m = None
        if self.camera is not None:
            _, near = self.camera.nearest()
            near_m = near.double() * self.config.depth_range_m
        wb = self.sim.wingbeat.double()
        quantities = rewards.StepQuantities(
            d=d, distance_before=distance_before, distance_after=distance,
            amp_deg=torch.rad2deg(wb[..., AMP_CMD]), freq_hz=wb[..., FREQ_CMD], stats=self.stats,
            speed=self.sim.velocity.double().norm(dim=-1), accel=self.accel,
            omega=self.sim.angular_velocity.double(), omega_dot=self.omega_dot, near_m=near_m,
            sensing_m=self.config.sensing_range_m, delta_m=self.config.goal_delta_m,
            delta_fine_m=self.goal_fine_delta, terminated=terminated, q_before=q_before,
            q_after=self.sim.quaternion.double(), first_reach=first_reach,
            top_speed_step_m=self.top_speed_step_m(), reach_radius_m=self.reach_radius,
            approach_floor_m=self.approach_floor,
            steps_left=(self.max_steps - self.steps).clamp(min=0).double(), held=held)
        terms = rewards.compute_terms(self.reward_names, quantities)
        terms = torch.where(diverged[:, None], torch.zeros_like(terms), torch.nan_to_num(terms))
        self.terms.copy_(terms)
        clip = self.reward_clipped
        total = rewards.weighted_reward(terms * clip, self.weights.double(), self.reward_signs)
        if self.config.reward_clip is not None:
            total = total.clamp(-self.config.reward_clip, self.config.reward_clip)
        if self.reward_paid_once:  # terms paid once (finish) are outside the per-step clip
            total = total + rewards.weighted_reward(terms * ~clip, self.weights.double(), self.reward_signs)
        self.rewards.copy_(total)

    # ------------------------------------------------------------------ the contract's queries
    def body_length_m(self) -> torch.Tensor:
        return self.body_length

    def control_period_s(self) -> torch.Tensor:
        return self.period.double()

    def species_names(self) -> list:
        return list(self._species_names)

    def body_positions_m(self) -> torch.Tensor:
        return self.sim.position

    def wing_commands(self, actions: torch.Tensor):
        amp, freq, _ = self.commands(actions.double())
        return torch.rad2deg(amp), freq

    def get_state(self) -> dict:
        out = {f"sim.{k}": getattr(self.sim, k).clone() for k in _SIM_TENSORS}
        out.update({f"env.{k}": getattr(self, k).clone() for k in _ENV_TENSORS})
        out["counts"] = {k: int(v) for k, v in self.counts.items()}
        return out

    def set_state(self, state: dict):
        for k in _SIM_TENSORS:
            saved, target = state[f"sim.{k}"], getattr(self.sim, k)
            if k == "diag" and saved.shape[1:] != target.shape[1:]:  # v1 runs saved 18 columns
                target.zero_()
                target[:, :saved.shape[1]].copy_(saved)
            else:
                target.copy_(saved)
        for k in _ENV_TENSORS:
            if f"env.{k}" in state or k != "reached":  # runs before env-owned rewards had no `reached`
                setattr(self, k, state[f"env.{k}"].clone().to(self.device))
        self.counts = dict(state["counts"])
        self.has_reset = True  # a restored env continues where the saved one was
        self._observe()

    def close_extras(self, **kwargs):
        pass
