"""`FlightVectorEnv`: the contract between a vectorized environment and the trainer, the episode
runner (`eval`, the demo's swarm) and export.

A gymnasium 1.x `VectorEnv` on torch tensors with same-step autoreset: `step` returns
(obs, reward (N,), terminated (N,), truncated (N,), info) where obs is a dict with "state"
(N, S) float32 (and "depth" (N, 1, H, W) with vision), the reward is the env's own total of
its named terms, and info holds "reward_terms" (N, K) raw terms in `reward_names` order,
"distance_m" (N,) to the target, "collision" (N,) bool (with the scene or, where insects share a
world, another insect; "insect_collision" (N,) bool, optional, the latter alone), optionally
"reached" (N,) bool (within the reach radius at this step or an earlier one of the episode; the
episode tracker otherwise compares "distance_m" with the radius), and for episodes that ended in
the step "final_obs" (their last observation) with the mask "_final_obs" (N,).
"""

from __future__ import annotations

import torch
from gymnasium.vector import AutoresetMode, VectorEnv


class FlightVectorEnv(VectorEnv):
    """Attributes every implementation sets: `num_envs`, `device`, `task` (tasks.Task),
    `single_observation_space` (Dict), `single_action_space` (Box in [-1, 1]), `obs` (the dict
    the last reset/step returned, stable storage), `reward_names`, `reward_signs` (K,),
    `weights` (K,) float32 tensor (the weights its reward uses now; the trainer sets them with
    `set_reward_weights`),
    `max_steps` (N,) int64 control steps per episode, `observes_time` (the state carries the
    time left: the limit then ends the task's return), `trim_action` ((N, A) or None: the
    hover command a fresh policy starts at), `sim` (the Simulator, or None for a stand-in
    without one)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    trim_action = None
    sim = None
    observes_time = False

    def body_length_m(self) -> torch.Tensor:
        """(N,) float64 m: each insect's body length (the unit of the success radii)."""
        raise NotImplementedError

    def control_period_s(self) -> torch.Tensor:
        """(N,) float64 s: each insect's control interval."""
        raise NotImplementedError

    def species_names(self) -> list:
        """The species each sub-environment flies."""
        raise NotImplementedError

    def body_positions_m(self) -> torch.Tensor:
        """(N, 3) m, world frame: each insect's position now."""
        raise NotImplementedError

    def wing_commands(self, actions: torch.Tensor):
        """(amplitude deg (N, 2), frequency Hz (N, 2)) that actions (N, A) in [-1, 1] command, or
        None for an env without wings."""
        return None

    def set_reward_weights(self, w: torch.Tensor):
        """Make the reward weigh its terms by w (K,) from the next step on (copied into `weights`
        in its dtype and device; no gradient flows)."""
        with torch.no_grad():
            self.weights.copy_(w.to(self.weights.dtype))

    def get_state(self) -> dict:
        """A snapshot of everything that determines the env's future, for exact resume."""
        raise NotImplementedError

    def set_state(self, state: dict):
        """Continue from a `get_state` snapshot."""
        raise NotImplementedError
