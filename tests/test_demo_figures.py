"""The demo's published figures belong to its policies and settings (issue 42: the README said
119 and 116 arrivals long after the policies and the demo had changed, and 12 and 0 arrived).

taichi_insect/data/demo_figures.json records what `make demo` measured, with the settings and
each policy's sha256 (tools/record_demo_figures.py writes it from a run's metrics.json). These
tests fail when a shipped policy or a demo default changes without a new record, when the README
or docs/demo.md quote other figures, or when the record falls below the demo's promise (80 % of
each species at the goal). The demo itself is flown at a tiny size by tests/test_swarm.py."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from taichi_insect.apps import demo
from taichi_insect.rl.eval.policies import demo_policy

ROOT = Path(__file__).resolve().parents[1]
RECORD = json.loads(demo.FIGURES.read_text())
NAMES = {"hoverfly": "hoverflies", "morpho": "Morphos"}


def test_the_record_is_of_the_demos_defaults():
    assert RECORD["settings"] == {"insects": demo.DEMO_INSECTS, "seconds": demo.DEMO_SECONDS,
                                  "scene": demo.DEMO_SCENE, "seed": demo.DEMO_SEED}, \
        "the demo's defaults changed: run `make demo` and tools/record_demo_figures.py"


def test_the_record_is_of_the_shipped_policies_the_demo_flies():
    for species, figures in RECORD["species"].items():
        path = demo_policy(species)
        assert path is not None and path.name == figures["policy"]
        assert hashlib.sha256(path.read_bytes()).hexdigest() == figures["policy_sha256"], \
            f"{path.name} changed since the demo's figures were measured: run `make demo` and " \
            "tools/record_demo_figures.py"


def test_the_demo_keeps_its_promise():
    for species, figures in RECORD["species"].items():
        assert figures["reached_goal"] >= 0.8 * figures["insects"], (species, figures)
        assert figures["reached_goal"] + figures["collisions"] <= figures["insects"]


def quoted() -> str:
    parts = [f"{f['reached_goal']} of {f['insects']} {NAMES[s]}" for s, f in RECORD["species"].items()]
    return " and ".join(parts)


def test_readme_and_demo_docs_quote_the_recorded_figures():
    expected = quoted()
    for doc in (ROOT / "README.md", ROOT / "docs" / "demo.md"):
        text = " ".join(doc.read_text().split())
        assert expected in text, f"{doc.name} must say '{expected}' (the recorded demo figures)"
        seconds = f"{demo.DEMO_SECONDS:g} s"
        assert f"for {seconds}" in text, f"{doc.name} must give the demo's {seconds}"
