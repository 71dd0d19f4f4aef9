"""`InsectVectorEnv`: N insects in one scene as a gymnasium 1.x VectorEnv on torch tensors.

The env is the composition of its terms, each kind in its own registry:
- actions (actions.py): paper, extended, symmetric, onto the wing commands;
- observations (observations.py): the parts of "state" (N, S) float32 and the depth image;
- rewards (rewards.py, reward_total.py): sum_i sign_i w_i r_i of the named terms, the raw
  terms (N, K) in info["reward_terms"];
- terminations (terminations.py): collision, insect_collision, out of bounds, divergence, arrival;
- events (events.py): spawn, targets, the wind's draw, the episode's reset and its push, by mask;
- disturbances (disturbances.py): the wind and the push before the physics, the recovery after.
The task (tasks.py) owns spawn heights, targets, the time limit (truncation), the scene,
vision and success.

One `step` = actions -> wind and push -> physics (one Taichi launch for the control interval) ->
park the diverged -> contacts -> recovery -> observations -> terminations, rewards -> same-step reset.
Observations, rewards and flags are torch tensors on the simulator's device, written in
place (the same storage every step); no Python loop over insects. Clipped and non-finite
actions, divergences, collisions and episodes are counted in info["counts"].
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector.utils import batch_space

import taichi_insect.rl.env.worlds as worlds
from taichi_insect.rl.env import (
    actions,
    events,
    insect_setup,
    insect_world,
    observations,
    residual,
    reward_total,
    terminations,
)
from taichi_insect.rl.env import disturbances as disturbed
from taichi_insect.rl.env.config import EnvConfig
from taichi_insect.rl.env.env_base import FlightVectorEnv
from taichi_insect.rl.env.env_queries import EnvQueries
from taichi_insect.rl.env.env_state import restore, snapshot
from taichi_insect.rl.env.hashing import check_seed
from taichi_insect.rl.env.per_insect import per_insect, species_statistics
from taichi_insect.rl.env.tasks import REACH_RADIUS_BODY_LENGTHS, cruise_speed
from taichi_insect.rl.env.tasks import get as get_task
from taichi_insect.rl.env.trim_commands import trim_command


class InsectVectorEnv(EnvQueries, FlightVectorEnv):
    """See the module docstring. `config`: EnvConfig; overrides: its fields."""

    def __init__(self, config: EnvConfig | None = None, **overrides):
        from taichi_insect.scenes.scene import load_scene

        cfg = (config or EnvConfig()).replace(**overrides) if overrides else (config or EnvConfig())
        self.config, self.task, self.num_envs = cfg, get_task(cfg.task), cfg.num_envs
        self.sim, self.species_index = insect_setup.build_simulator(cfg)
        self.device, self.sim_dtype = self.sim.device, self.sim.dtype
        self.scene = load_scene(cfg.scene_name)
        sp, idx, dev, sim_cfg = self.sim.species, self.species_index, self.device, cfg.simulation
        self._species_names = [sp[k].name for k in idx]
        trims = [trim_command(s.path, sim_cfg.model, sim_cfg.kinematics, cfg.physics) for s in sp]
        self.action_term = actions.TERMS[cfg.action.term]
        self.action_names, self.n_actions = self.action_term.components, len(self.action_term.components)
        self.ranges = actions.command_ranges(sp, idx, dev, self.task.wings_may_stop, cfg.action)
        self.trim_action = actions.trim_action(self.action_term, self.ranges, trims, sp, idx)
        self.wing_trim_action = self.trim_action
        """(N, A) the trim as the actions the wings are commanded by: trim_action, except in a residual
        env, whose trim_action (the policy's neutral action) is 0 (residual.py); the muscle delay's
        queue starts full of it (action_delay.py)."""
        spawn_speeds = [float(cfg.events.spawn_speed_m_s.get(k, 0.0)) for k in cfg.species]
        self.spawn = events.spawn_state(sp, spawn_speeds, trims, idx, sim_cfg.model, sim_cfg.kinematics,
                                        cfg.physics)
        self.stats = species_statistics(sp, idx, dev)  # Eqs 14-15
        self.period = self.sim.control_period.clone()
        self._top_speed_step = (self.stats["v_max"] * self.period).double()
        self.limit_steps = insect_setup.episode_steps(self.task, cfg, sp, idx, self.scene, self.period)
        """(N,) int64: the configured time limit in control steps; `max_steps` (N,) is each current
        episode's own (the task's, at most this: events.targets)."""
        self.max_steps = self.limit_steps.clone()
        self.t_max = int(self.limit_steps.max())
        self.speeds = np.array([cruise_speed(s) for s in sp])[idx]
        self.task_data = self.task.prepare(cfg, sp)
        self.body_length = per_insect([s.body_length_m for s in sp], idx, dev)
        self.reach_radius = REACH_RADIUS_BODY_LENGTHS * self.body_length
        self.approach_floor = cfg.reward_settings.approach_floor_body_lengths * self.body_length
        self.track_bound = cfg.task_options.track_bound_body_lengths * self.body_length
        self.track_scale = cfg.reward_settings.track_tolerance_body_lengths * self.body_length
        fine = cfg.reward_settings.goal_fine_delta_body_lengths
        self.goal_fine_delta = None if fine <= 0 else fine * self.body_length
        self.worlds = worlds.build(self)  # insects that share a scene (worlds.py), or None
        self.collider, self.camera = insect_setup.build_sensors(self.scene, sp, idx, cfg)
        self.observation_terms = observations.observation_terms(cfg)
        self.termination_terms = terminations.termination_terms(cfg)
        self.failure_terms, self.ending_terms = terminations.split_by_failure(self.termination_terms)
        self.observes_time = "time_left" in self.observation_terms
        insect_world.build(self)
        disturbed.build(self)
        self.reward_setup = reward_total.reward_setup(cfg.rewards, cfg.reward_settings.clip, dev)
        self.reward_names, self.reward_signs = self.reward_setup.names, self.reward_setup.signs
        self._allocate()
        self.residual_base = residual.build(self)  # a controller the actions correct, or None

    def _allocate(self):
        """The spaces and the stable buffers the env writes in place."""
        n, dev = self.num_envs, self.device
        self.single_observation_space = observations.single_space(self, self.observation_terms)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (self.n_actions,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        f32, f64 = dict(device=dev, dtype=torch.float32), dict(device=dev, dtype=torch.float64)
        self.obs = {"state": torch.zeros(n, self.single_observation_space["state"].shape[0], **f32)}
        if "depth" in self.observation_terms:
            self.obs["depth"] = self.camera.depth
        self.rewards = torch.zeros(n, **f32)
        self.terminated = torch.zeros(n, dtype=torch.bool, device=dev)
        self.truncated = torch.zeros(n, dtype=torch.bool, device=dev)
        self.terms = torch.zeros(n, len(self.reward_names), **f32)
        self.weights = torch.tensor([self.config.rewards[k] for k in self.reward_names], **f32)
        self.reached = torch.zeros(n, dtype=torch.bool, device=dev)
        self.targets = torch.zeros(n, self.t_max + 1, 3, **f64)
        self.episode_reference = torch.full((n, 2), float("nan"), **f64)
        """(N, 2): each current episode's reference (index in the task's list) and start on it (s),
        for the tasks that fly one (`track`; NaN otherwise). Not in the snapshot: `eval` reads it."""
        self.steps = torch.zeros(n, dtype=torch.int64, device=dev)
        self.episode = torch.zeros(n, dtype=torch.int64, device=dev)
        self.seeds = torch.arange(n, dtype=torch.int64, device=dev) + self.config.seed
        self.prev_vel, self.prev_omega = torch.zeros(n, 3, **f64), torch.zeros(n, 3, **f64)
        self.accel, self.omega_dot = torch.zeros(n, 3, **f64), torch.zeros(n, 3, **f64)
        self.has_reset = False
        self.counts = dict.fromkeys(terminations.COUNTS, 0)
        self.final_obs = {k: torch.zeros_like(v) for k, v in self.obs.items()}

    def reset(self, *, seed=None, options=None):
        """Reset all sub-environments (or options["reset_mask"]); seed i = seed + i."""
        if seed is not None:
            seed = check_seed(seed, self.num_envs)
        mask = events.reset_mask(options, self.num_envs, self.device, self.worlds)  # checked first
        if seed is not None:
            self.seeds = torch.arange(self.num_envs, dtype=torch.int64, device=self.device) + seed
            self.episode.zero_()
        self.has_reset = True
        events.run_reset_events(self, mask, clock_offset=bool(options.get("randomize_clocks", True))
                                if options else True)
        observations.observe(self, self.observation_terms)
        return self.obs, {}

    # ------------------------------------------------------------------ the step
    def commands(self, a: torch.Tensor):
        """Wing commands of actions a (N, A) in [-1, 1], float64: {amplitude (N, 2) rad,
        frequency (N, 2) Hz, and the biases the action term commands (rad)} (actions.py)."""
        return self.action_term.commands(self.ranges, a)

    def _apply_actions(self, a):
        if not self.has_reset:
            raise RuntimeError("step() before reset(): call env.reset(seed=...) first")
        a = actions.checked_actions(a, self.num_envs, self.action_names, self.device)
        a = residual.combine(self, actions.sanitise(a, self.trim_action, self.counts))
        cmd = self.commands(disturbed.delayed(self, a))
        self.sim.set_commands(**cmd)

    def _dynamics_estimates(self):
        v, w = self.sim.velocity.double(), self.sim.angular_velocity.double()
        dt = self.period[:, None]
        self.accel, self.omega_dot = (v - self.prev_vel) / dt, (w - self.prev_omega) / dt
        self.prev_vel, self.prev_omega = v.clone(), w.clone()

    def step(self, actions):
        waiting = worlds.waiting(self)
        d_before = self._target() - self.sim.position.double()
        distance_before = d_before.norm(dim=-1)  # distance_m()
        q_before = self.sim.quaternion.double().clone()
        self._apply_actions(actions)
        disturbed.before_physics(self)
        rescued_before = self.sim.rescued
        self.sim.advance()
        self.counts["rescued"] = self.counts.get("rescued", 0) + self.sim.rescued - rescued_before
        self.steps += 1
        self._dynamics_estimates()
        diverged = terminations.diverged(self.sim, self.config.termination)
        if bool(diverged.any()):  # keep the batch finite
            self.sim.park(diverged)
        contacts = self.collider.check_pose(self.sim.state)
        contacts, diverged = worlds.outcome_in_scene(self, waiting, contacts, diverged)
        insect_hits = insect_world.after_physics(self, diverged)
        disturbed.after_physics(self)
        observations.observe(self, self.observation_terms)
        d = self._target() - self.sim.position.double()
        distance = d.norm(dim=-1)
        held = self.reached.clone()  # arrived at an earlier step
        first_reach = ~self.reached & (distance < self.reach_radius)
        self.reached |= first_reach
        outcome = terminations.StepOutcome(contacts, diverged, first_reach, insect_hits,
                                           lost=distance > self.track_bound)
        failed = terminations.any_of(self.failure_terms, outcome)
        quantities = reward_total.step_quantities(self, d, distance_before, distance, q_before, failed,
                                                  first_reach, held, d_before)
        terms, total = reward_total.step_reward(self.reward_setup, self.weights, quantities, diverged)
        self.terms.copy_(terms)
        self.rewards.copy_(total)
        arrived = terminations.any_of(self.ending_terms, dataclasses.replace(outcome, failed=failed))
        self.terminated.copy_(failed | arrived)
        self.truncated.copy_((self.steps >= self.max_steps) & ~self.terminated)
        terminations.count(self.counts, contacts, diverged, insect_hits)
        info = {"reward_terms": self.terms, "counts": dict(self.counts), "diverged": diverged,
                **terminations.collision_flags(contacts, insect_hits), "distance_m": distance.float(),
                "arrived": arrived, "reached": self.reached.clone()}
        worlds.quiet_step(self, waiting, info)
        disturbed.record(self, failed, info)
        self._autoreset(info)
        return self.obs, self.rewards, self.terminated, self.truncated, info

    def _autoreset(self, info: dict):
        """Same-step autoreset of the episodes that ended, their last observation in info."""
        done = self.terminated | self.truncated
        if bool(done.any()):
            self.counts["episodes"] += int(done.sum())
            for k, v in self.obs.items():
                self.final_obs[k].copy_(v)
            info["final_obs"] = self.final_obs
            info["_final_obs"] = done.clone()
            reset = worlds.to_reset(self, done)
            events.run_reset_events(self, reset)
            observations.observe(self, self.observation_terms, render_mask=reset)

    def get_state(self) -> dict:
        return snapshot(self)

    def set_state(self, state: dict):
        restore(self, state)
        observations.observe(self, self.observation_terms)
