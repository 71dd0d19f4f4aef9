"""The trained policies shipped in the package (`taichi_insect/data/policies/`, see its README).

File names are `<species>_<task>_<action set>.pt`; `shipped(species, task)` is the path or None.
"""

from __future__ import annotations

from pathlib import Path

from taichi_insect.validation import data_file_stems

POLICY_DIR = Path(__file__).resolve().parents[2] / "data" / "policies"


def shipped(species: str, task: str, action_set: str = "extended") -> Path | None:
    path = POLICY_DIR / f"{species}_{task}_{action_set}.pt"
    return path if path.exists() else None


def demo_policy(species: str) -> Path | None:
    """The policy the demo flies: `avoid` (vision, crosses the obstacles) when shipped, else `goal`."""
    return shipped(species, "avoid") or shipped(species, "goal")


def available() -> list[str]:
    return [f"{stem}.pt" for stem in data_file_stems(POLICY_DIR, ".pt")]
