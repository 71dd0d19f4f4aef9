"""Termination terms: what ends an episode before its time limit (terminated, not truncated).

Each term of `TERMS` is a function of the step's `StepOutcome` giving (N,) bool:
- collision: the body touched an obstacle or the ground (failure).
- insect_collision: the body touched another insect of its world (failure; insect_world.py, only
  with simulation.insects_per_world != 1).
- out_of_bounds: the body left the scene's bounds (failure).
- divergence: a non-finite state, |v| > max_speed_m_s or |omega| > max_rate_rad_s (failure;
  the insect is parked at the origin until its reset, `Simulator.park`).
- track_lost: farther from the reference point than task_options.track_bound_body_lengths
  (failure; the `track` task always ends by it).
- arrival: the first step within the reach radius where no failure ended the episode
  (`end_at_target`, reach tasks): the episode ends there as a success (info["arrived"]).
Failures end the episode before the reward is paid (the reward's `terminated`); the others
after it. The truncation is the task's time limit. Adding a term: a function and a line in TERMS.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch

from taichi_insect.rl.env.term_order import in_registry_order


def diverged(sim, config) -> torch.Tensor:
    """(N,) bool: the insects whose state is non-finite, or faster than config.max_speed_m_s
    (m/s), or turning faster than config.max_rate_rad_s (rad/s) (config: the termination section)."""
    bad = ~sim.finite()
    bad |= sim.velocity.norm(dim=-1) > config.max_speed_m_s
    bad |= sim.angular_velocity.norm(dim=-1) > config.max_rate_rad_s
    return bad


@dataclass(frozen=True)
class StepOutcome:
    """What the terms read after the physics of a step: contacts (scenes.collision's, .contact
    and .out_of_bounds (N,) bool), diverged (N,) bool, first_reach (N,) bool (the first step of
    the episode within the reach radius), insect_contact (N,) bool (touching another insect of
    its world; None: every insect alone) and failed (N,) bool (the failures, once known)."""

    contacts: object
    diverged: torch.Tensor
    first_reach: torch.Tensor | None = None
    insect_contact: torch.Tensor | None = None
    failed: torch.Tensor | None = None
    lost: torch.Tensor | None = None
    """(N,) bool: farther from the target than the track bound (task_options.track_bound_body_lengths)."""


def collision(o: StepOutcome) -> torch.Tensor:
    return o.contacts.contact


def insect_collision(o: StepOutcome) -> torch.Tensor:
    return torch.zeros_like(o.diverged) if o.insect_contact is None else o.insect_contact


def out_of_bounds(o: StepOutcome) -> torch.Tensor:
    return o.contacts.out_of_bounds


def divergence(o: StepOutcome) -> torch.Tensor:
    return o.diverged


def track_lost(o: StepOutcome) -> torch.Tensor:
    return torch.zeros_like(o.diverged) if o.lost is None else o.lost


def arrival(o: StepOutcome) -> torch.Tensor:
    return o.first_reach & ~o.failed


@dataclass(frozen=True)
class TerminationTerm:
    """One named term: its function and whether it ends the episode as a failure."""

    name: str
    fn: Callable[[StepOutcome], torch.Tensor]
    failure: bool = True
    needs_target: bool = False
    """Only for tasks with one fixed target to reach (Task.reaches_target)."""


TERMS = {t.name: t for t in (
    TerminationTerm("collision", collision),
    TerminationTerm("insect_collision", insect_collision),
    TerminationTerm("out_of_bounds", out_of_bounds),
    TerminationTerm("divergence", divergence),
    TerminationTerm("track_lost", track_lost),
    TerminationTerm("arrival", arrival, failure=False, needs_target=True),
)}
DEFAULT_TERMS = ("collision", "out_of_bounds", "divergence")


def termination_terms(config) -> tuple:
    """The terms an env config ends episodes by: its termination section's, and those its task
    always ends on (Task.ends_on: `swarm` ends an insect's episode at its target)."""
    from taichi_insect.rl.env.tasks import get as get_task

    names = tuple(config.termination.terms) + tuple(get_task(config.task).ends_on)
    return in_registry_order("termination", names, TERMS)


def split_by_failure(names) -> tuple[tuple, tuple]:
    """(failure terms, the others) of a list of term names, each in the list's order."""
    return (tuple(n for n in names if TERMS[n].failure), tuple(n for n in names if not TERMS[n].failure))


def any_of(names, outcome: StepOutcome) -> torch.Tensor:
    """(N,) bool: the OR of the named terms (all False when there are none)."""
    out = None
    for n in names:
        hit = TERMS[n].fn(outcome)
        out = hit if out is None else out | hit
    return torch.zeros_like(outcome.diverged) if out is None else out


COUNTS = ("clipped_actions", "nonfinite_actions", "diverged", "collisions", "insect_collisions",
          "out_of_bounds", "episodes", "rescued")
"""The env's counters, info["counts"]: actions clipped and non-finite (actions.sanitise), and
through `count` the divergences, collisions with the scene and with other insects, exits from the
bounds; the episodes ended; the insects whose float32 step was rerun with the rescaled inverse
(Simulator.advance's `rescued`: finite again, not diverged)."""


def count(counts: dict, contacts, diverged: torch.Tensor, insect_contact: torch.Tensor | None):
    """Add a step's divergences, collisions with the scene and with other insects (those of
    insects that did not diverge) and exits from the bounds to the env's counts."""
    counts["diverged"] += int(diverged.sum())
    counts["collisions"] += int((contacts.contact & ~diverged).sum())
    counts["out_of_bounds"] += int((contacts.out_of_bounds & ~diverged).sum())
    if insect_contact is not None:
        hits = int((insect_contact & ~diverged).sum())
        counts["insect_collisions"] = counts.get("insect_collisions", 0) + hits


def collision_flags(contacts, insect_contact: torch.Tensor | None) -> dict:
    """The step's info entries: "collision" (N,) bool, touching the scene or another insect (what
    the episode records count as a collision), and "insect_collision" (N,) bool, another insect
    alone (all False when every insect is alone)."""
    if insect_contact is None:
        return {"collision": contacts.contact, "insect_collision": torch.zeros_like(contacts.contact)}
    return {"collision": contacts.contact | insect_contact, "insect_collision": insect_contact}
