"""`make demo` / `taichi-insect demo`: the main job on built-in defaults, headless.

Writes under OUT (default out/):
- wingbeats/<species>_wingbeats.png: baseline and modulated wingbeats (Eqs 1-2 vs cosine);
- trim/<species>.json: trim frequency, open-loop free flight, glide and climb checks;
- render/: a swarm of hoverflies and Morphos flown by the simulator open-loop at trim in
  the `pillars` scene: PNG frames, video.mp4, the insect-eye depth mosaic;
- aero_fit/: the Table II analog on the bumblebee CFD data (when ../shared is present);
- demo.json: a summary with every figure above.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path


def _run_json(argv) -> dict:
    from taichi_insect.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main([*argv, "--json"])
    if code != 0:
        raise RuntimeError(f"demo step {' '.join(argv)} failed with status {code}")
    return json.loads(buf.getvalue().strip().splitlines()[-1])


def run(out="out", species=("hoverfly", "morpho"), insects=16, seconds=1.0) -> dict:
    from taichi_insect.species import builtin_species_names
    from taichi_insect.wingbeat_demo import plot_species_wingbeats

    out = Path(out)
    log = lambda msg: print(f"demo: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    summary = {}
    log(f"wingbeats of {', '.join(builtin_species_names())}")
    summary["wingbeats"] = plot_species_wingbeats(builtin_species_names(), out / "wingbeats")
    summary["trim"] = {}
    for sp in species:
        log(f"trim checks of {sp}")
        res = _run_json(["trim", sp])
        (out / "trim").mkdir(parents=True, exist_ok=True)
        (out / "trim" / f"{sp}.json").write_text(json.dumps(res, indent=2, default=float))
        summary["trim"][sp] = {k: res[k] for k in ("trim_frequency_hz", "pitch_oscillation_first_beat_deg",
                                                   "glide_vz_m_s", "climb_vz_m_s")}
    summary["render"] = {}
    for sp in species:
        log(f"render: {insects} {sp} in the pillars scene for {seconds} s")
        summary["render"][sp] = _run_json(["render", "--scene", "pillars", "--species", sp,
                                           "-n", str(insects), "--seconds", str(seconds),
                                           "--insect-scale", "6", "--out", str(out / "render" / sp)])
    try:
        log("fit-aero on the bumblebee CFD data")
        fit = _run_json(["fit-aero", "--dataset", "bumblebee-cfd", "--out", str(out / "aero_fit")])
        summary["aero_fit"] = {name: {"coefficients": v.get("coefficients"),
                                      "heldout_normalised_error": v.get("test", {}).get("nerr")}
                               for name, v in fit["variants"].items()}
    except Exception as exc:  # ../shared absent: the rest of the demo still runs
        summary["aero_fit"] = {"skipped": str(exc)}
    (out / "demo.json").write_text(json.dumps(summary, indent=2, default=float))
    log(f"wrote {out / 'demo.json'}")
    return summary
