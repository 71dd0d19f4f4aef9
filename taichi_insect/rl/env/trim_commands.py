"""The trim: the wing command that holds each species' weight, where a fresh policy starts and
what a non-finite action is replaced by."""

from __future__ import annotations

import functools
import math
from typing import NamedTuple


class TrimCommand(NamedTuple):
    """A trim as the env commands it: frequency (Hz), stroke-mean offset (rad), body pitch (rad,
    or None where no full trim was solved) and stroke amplitude (rad, Eq 1's A, or None for the
    species' baseline)."""

    frequency_hz: float
    stroke_offset_rad: float
    body_pitch_rad: float | None
    amplitude_rad: float | None = None


@functools.lru_cache(maxsize=None)
def trim_command(species_path: str, model: str, kinematics: str,
                 physics: str = "v2", speed_m_s: float = 0.0) -> TrimCommand:
    """The TrimCommand that holds the species' weight (cached), in hover or in steady level
    flight at speed_m_s. With the coupled dynamics (physics v2, v3 with its flow terms) and the
    Fourier wingbeat, the full trim (trim.solve: cycle-mean Fx = 0, Fz = W and pitching moment 0
    together) at the baseline amplitude; where its frequency lies outside the species' range, the
    trim at the range's nearer edge with the amplitude solved instead (`in_range_trim`), when
    that one converges inside the amplitude range. Otherwise the tethered hover frequency at the
    species' flight pitch with no offset (the first milestone's start, which the v1 policies were
    trained from), whatever the speed."""
    from taichi_insect.physics import flow_terms, plausibility, trim
    from taichi_insect.rl.env.config import PHYSICS_DYNAMICS

    dynamics = PHYSICS_DYNAMICS[physics]
    if dynamics == "coupled" and kinematics == "fourier":
        terms = flow_terms.PHYSICS_TERMS.get(physics, ())
        res = trim.solve(species_path, speed_m_s=speed_m_s, model=model, terms=terms)
        if res["converged"]:
            edge = None if res["frequency_in_range"] else in_range_trim(
                species_path, res["frequency_hz"], speed_m_s, model, terms)
            return edge or TrimCommand(res["frequency_hz"], math.radians(res["stroke_offset_deg"]),
                                       math.radians(res["body_pitch_deg"]))
    f, _, _ = plausibility.trim_frequency(species_path, model, kinematics, dynamics=dynamics)
    return TrimCommand(f, 0.0, None)


def in_range_trim(species_path: str, frequency_hz: float, speed_m_s: float, model: str,
                  terms) -> TrimCommand | None:
    """The trim with the frequency held at the species' range edge nearest frequency_hz (Hz, a
    trim frequency outside the range) and the amplitude, offset and pitch solved, or None where
    that one does not converge inside the solver's bounds (the amplitude range among them)."""
    from taichi_insect.physics import trim
    from taichi_insect.physics.species import load_species

    edge = in_range_hz(frequency_hz, load_species(species_path))
    res = trim.solve(species_path, speed_m_s=speed_m_s, model=model, terms=terms,
                     unknowns=("amplitude_deg", "stroke_offset_deg", "body_pitch_deg"),
                     held={"frequency_hz": edge})
    if not res["converged"]:
        return None
    return TrimCommand(edge, math.radians(res["stroke_offset_deg"]), math.radians(res["body_pitch_deg"]),
                       math.radians(res["amplitude_deg"]))


def in_range_hz(frequency_hz: float, species) -> float:
    """A frequency (Hz) clamped to the species' allowed range."""
    lo, hi = species.frequency_range_hz
    return min(max(frequency_hz, lo), hi)


LEVEL_TRIM_GRID_M_S = 0.1
"""Spacing (m/s) of the level-flight trims `level_trim` interpolates between (each solved once)."""


def level_trim(species, model: str, kinematics: str, physics: str, speed_m_s: float) -> tuple[float, float]:
    """(wingbeat frequency Hz within the species' range, body pitch rad nose up) of steady level
    flight at the airspeed speed_m_s (m/s, >= 0): linear between the trim_commands at the two
    multiples of LEVEL_TRIM_GRID_M_S around it (cached, so a batch of spawns in varied air solves
    a few trims, not one each); the species' flight pitch where a trim solved none."""
    low = math.floor(speed_m_s / LEVEL_TRIM_GRID_M_S)
    share = speed_m_s / LEVEL_TRIM_GRID_M_S - low
    ends = [trim_command(species.path, model, kinematics, physics, round(k * LEVEL_TRIM_GRID_M_S, 9))
            for k in (low, low + 1)]
    pitch = [species.body_pitch_rad if t.body_pitch_rad is None else t.body_pitch_rad for t in ends]
    frequency = (1 - share) * ends[0].frequency_hz + share * ends[1].frequency_hz
    return in_range_hz(frequency, species), (1 - share) * pitch[0] + share * pitch[1]
