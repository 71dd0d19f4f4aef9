"""The hold controller in wind, one part at a time, as JSON lines on stdout: the table of
docs/disturbances.md, "The hold in wind".

Each row flies the hold alone (`eval --controller hold`) in a recover checkpoint's env, its world
as trained unless --world says otherwise, with the HoldGains of the row (the defaults with the
row's changes) and with or without the spawn into the wind, and prints the success, the hover's
RMS distance (body lengths, median and p90 over episodes) and each axis's recovered / in-time
shares.

Usage: python tools/hold_wind_ablation.py CHECKPOINT [--episodes 64] [--seed 1111]
       [--world as_trained|still|turbulence] [--rows default]
  rows: "default" (the docs' rows for that species) or rows separated by ";", each
  "into=0|1[,FIELD=VALUE ...]" with HoldGains fields (numbers, or none for wind_advance_ratio).
"""

from __future__ import annotations

import argparse
import sys

import taichi_insect.rl.eval.evaluate as evaluate_module
from taichi_insect.jsonio import dumps
from taichi_insect.rl.baselines.hold_controller import HoldController, HoldGains

ROWS = {
    "drosophila": ("into=0,wind_advance_ratio=none; into=1,wind_advance_ratio=none; into=1; "
                   "into=1,wind_attitude_integral_hz=0; into=1,wind_attitude_hz=10,wind_roll_hz=20; "
                   "into=1,wind_max_tilt_deg=5; into=1,wind_position_integral_hz=0; into=0"),
    "hoverfly": "into=0,wind_advance_ratio=none; into=1,wind_advance_ratio=none; into=1",
}
WORLDS = {"as_trained": {}, "still": {"simulation": {"wind": {"kind": "still"}}},
          "turbulence": {"simulation": {"wind": {"kind": "turbulence"}}}}


def parse_row(text: str) -> tuple[bool, dict]:
    """(spawn into the wind, HoldGains changes) of one row "into=1,FIELD=VALUE,..."."""
    into, changes = True, {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        key, _, value = item.partition("=")
        if key == "into":
            into = value == "1"
        elif key not in HoldGains.__dataclass_fields__:
            raise SystemExit(f"hold_wind_ablation: {key!r} is no HoldGains field")
        else:
            changes[key] = None if value == "none" else float(value)
    return into, changes


def fly(checkpoint: str, episodes: int, seed: int, world: str, into: bool, changes: dict) -> dict:
    """One row: eval's outcome of the hold with these gains (the controller `hold` built with them)."""
    evaluate_module._controller = lambda name, env: HoldController(env, HoldGains(**changes))
    out = evaluate_module.evaluate(checkpoint, episodes=episodes, seed=seed, controller="hold",
                                   events={"spawn_into_wind": into}, **WORLDS[world])
    rms = out["rms_error_body_lengths"]
    return {"spawn_into_wind": into, "gains": changes, "success": out["success_rate"],
            "rms_body_lengths": [rms["median"], rms["p90"]],
            "recovered_in_time": {a: [r["recovered_rate"], r["recovered_in_real_time_rate"]]
                                  for a, r in out["recovery"].items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--episodes", type=int, default=64)
    ap.add_argument("--seed", type=int, default=1111)
    ap.add_argument("--world", choices=tuple(WORLDS), default="as_trained")
    ap.add_argument("--rows", default="default")
    args = ap.parse_args(argv)
    rows = args.rows
    if rows == "default":
        species = next((k for k in ROWS if k in args.checkpoint), None)
        if species is None:
            raise SystemExit(f"hold_wind_ablation: no default rows for {args.checkpoint}; give --rows")
        rows = ROWS[species]
    for text in rows.split(";"):
        print(dumps(fly(args.checkpoint, args.episodes, args.seed, args.world, *parse_row(text))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
