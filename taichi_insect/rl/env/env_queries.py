"""`EnvQueries`: the vector env's answers to the contract's queries (env_base.FlightVectorEnv):
its insects' targets, distances, time left, body lengths, control periods, species, positions,
wing commands and which insects are in the scene. Reads the attributes `InsectVectorEnv` sets
(targets (N, T + 1, 3) world m, steps (N,), max_steps (N,), period (N,) s, sim, worlds, ...).
"""

from __future__ import annotations

import torch


class EnvQueries:
    """The queries of `InsectVectorEnv` (a mixin: it holds no state of its own)."""

    def distance_m(self) -> torch.Tensor:
        """(N,) float64 m: each insect's distance to its current target (|d| of Eq 13), for the
        current observation (after any reset)."""
        return (self._target() - self.sim.position.double()).norm(dim=-1)

    def time_left(self) -> torch.Tensor:
        """(N,) float64: the fraction of each insect's episode left, 1 - step / time limit."""
        return (1.0 - self.steps.double() / self.max_steps.double()).clamp(0.0, 1.0)

    def top_speed_step_m(self) -> torch.Tensor:
        """(N,) float64 m: one control period's travel at the species' top speed (the upper end
        of its measured speed range); the unit of the progress reward (fixed per env)."""
        return self._top_speed_step

    def target_velocity(self) -> torch.Tensor:
        """(N, 3) float64 world m/s: the target's velocity over the control interval ahead,
        (target at step k + 1 - target at k) / period (the last interval's at the time limit;
        zero for a fixed target)."""
        k = torch.clamp(self.steps, max=self.t_max - 1)
        rows = torch.arange(self.num_envs, device=self.device)
        return (self.targets[rows, k + 1] - self.targets[rows, k]) / self.period.double()[:, None]

    def reference_ahead(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(positions (N, K, 3) world m, velocities (N, K, 3) world m/s) of each insect's target at
        the K = task_options.track_ahead times k x track_ahead_s ahead (k = 1..K): linear between
        the targets of the control steps, held at the last one; the velocity that of the
        control interval holding the time."""
        opts = self.config.task_options
        k = torch.arange(1, opts.track_ahead + 1, device=self.device, dtype=torch.float64)
        at = (self.steps.double()[:, None] + k[None] * opts.track_ahead_s / self.period.double()[:, None])
        at = at.clamp(0.0, float(self.t_max))
        lo = at.floor().long().clamp(max=self.t_max - 1) if self.t_max > 0 else at.floor().long()
        frac = (at - lo.double())[..., None]
        rows = torch.arange(self.num_envs, device=self.device)[:, None]
        a = self.targets[rows, lo]
        b = self.targets[rows, (lo + 1).clamp(max=self.t_max)]
        return a + frac * (b - a), (b - a) / self.period.double()[:, None, None]

    def target_m(self) -> torch.Tensor:
        """(N, 3) float64 world m: each insect's current target (after any reset)."""
        return self._target()

    def _target(self) -> torch.Tensor:
        return self.target_ahead(0)

    def target_ahead(self, n) -> torch.Tensor:
        """(N, 3) float64 world m: each insect's target n control steps ahead (an int, or (N,) int64
        per insect), held at the time limit's."""
        k = torch.clamp(self.steps + n, max=self.t_max)
        return self.targets[torch.arange(self.num_envs, device=self.device), k]

    def body_length_m(self) -> torch.Tensor:
        return self.body_length

    def control_period_s(self) -> torch.Tensor:
        return self.period.double()

    def species_names(self) -> list:
        return list(self._species_names)

    def body_positions_m(self) -> torch.Tensor:
        return self.sim.position

    @property
    def active(self) -> torch.Tensor | None:
        """(N,) bool: the insects in the scene for the observation last returned (None: all, no
        worlds); a waiting one's next transition does not count (worlds.py)."""
        return None if self.worlds is None else self.worlds.active

    def wing_commands(self, actions: torch.Tensor):
        cmd = self.commands(actions.double())
        return torch.rad2deg(cmd["amplitude"]), cmd["frequency"]

