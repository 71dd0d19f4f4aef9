"""Record the demo's figures after a run: `python tools/record_demo_figures.py [out/demo/metrics.json]`.

Writes taichi_insect/data/demo_figures.json: the demo's settings (insects, seconds, scene, seed),
the sha256 of each policy it flew and, per species, how many insects reached the goal, collided
or were still flying. tests/test_demo_figures.py holds the README and docs/demo.md to these
figures and fails when a shipped policy or the demo's defaults change without a new record.
Run it after `make demo` on a clean checkout, then update the README's and docs/demo.md's
sentence that quotes the figures (the test says what it expects).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from taichi_insect.apps import demo  # noqa: E402
from taichi_insect.atomic import write_json  # noqa: E402


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def main(argv) -> int:
    metrics_path = Path(argv[0] if argv else ROOT / "out" / "demo" / "metrics.json")
    m = json.loads(metrics_path.read_text())
    settings = {"insects": m["insects"], "seconds": m["seconds"], "scene": m["scene"], "seed": m["seed"]}
    defaults = {"insects": demo.DEMO_INSECTS, "seconds": demo.DEMO_SECONDS, "scene": demo.DEMO_SCENE,
                "seed": demo.DEMO_SEED}
    if settings != defaults:
        print(f"error: {metrics_path} was flown with {settings}, not the demo's defaults {defaults}",
              file=sys.stderr)
        return 2
    species = {}
    for name, o in m["species"].items():
        ckpt = Path(o["checkpoint"])
        species[name] = {"policy": ckpt.name, "policy_sha256": sha256(ckpt), "insects": o["insects"],
                         "reached_goal": o["reached_goal"], "collisions": o["collisions"],
                         "still_flying": o["still_flying"], "time_to_goal_s": o["time_to_goal_s"]}
    record = {"settings": settings, "species": species, "measured": time.strftime("%Y-%m-%d"),
              "simulation_wall_s": m.get("simulation_wall_s"), "total_wall_s": m.get("total_wall_s")}
    print(write_json(demo.FIGURES, record))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
