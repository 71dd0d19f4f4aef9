"""Scene commands for `taichi-insect`: `render` (open loop or `--policy`), `export-flight`,
`scene list|show`, `bench camera`.

`add_commands(subparsers)` registers them on the main parser; `run_camera_bench(args)`
is the handler of the camera benchmark (wired as `taichi-insect bench camera`), and
`add_bench_arguments(parser)` adds its options. With `--json` a command prints exactly
one JSON object on stdout; progress and Taichi's banner go to stderr.
"""

from __future__ import annotations

import contextlib
import sys

from taichi_insect.apps.output import emit as _emit
from taichi_insect.apps.output import log as _log
from taichi_insect.progress import NO_PROGRESS_HELP


def _init(precision: str | None = None):
    """Start Taichi (f32 unless already started) with its banner on stderr, so stdout
    holds only the command's output."""
    from taichi_insect import backend

    sys.stdout.flush()
    with contextlib.redirect_stdout(sys.stderr):
        return backend.ensure(precision=precision)


def run_scene(args) -> int:
    from taichi_insect.scenes.scene import builtin_scene_names, load_scene

    if args.action == "list":
        rows = [load_scene(n).summary() for n in builtin_scene_names()]
        text = "\n".join(f"{r['name']:10s} {r['n_obstacles']:6d} obstacles  {r['description']}" for r in rows)
        _emit(args, {"scenes": rows}, text)
        return 0
    if not args.name:
        raise SystemExit("scene show: give a scene NAME or PATH")
    summary = load_scene(args.name).summary()
    _emit(args, summary, "\n".join(f"{k:18s} {v}" for k, v in summary.items()))
    return 0


def run_render(args) -> int:
    import math
    from pathlib import Path

    from taichi_insect.physics.species import load_species
    from taichi_insect.render.poses import straight_flight
    from taichi_insect.render.render import render_trajectory
    from taichi_insect.scenes.scene import load_scene

    if args.n < 1 or not (math.isfinite(args.seconds) and args.seconds > 0) \
            or not (math.isfinite(args.fps) and 0 < args.fps <= 1000):
        raise ValueError("render: need -n >= 1, --seconds finite > 0 and --fps in (0, 1000]")
    if not (16 <= args.width <= 7680 and 16 <= args.height <= 4320):
        raise ValueError(f"render: --width must lie in [16, 7680] and --height in [16, 4320] pixels; got "
                         f"{args.width} x {args.height}")
    if not (math.isfinite(args.insect_scale) and 0 < args.insect_scale <= 1000):
        raise ValueError(f"render: --insect-scale must lie in (0, 1000]; got {args.insect_scale}")
    insect_frames = args.n * args.seconds * args.fps
    if insect_frames > 10**6:
        raise ValueError(f"render: -n x --seconds x --fps = {insect_frames:.3g} insect-frames; allowed: "
                         "at most 10^6")
    wind = _wind_table(args.wind)
    if args.policy:
        return _render_policy(args, wind)
    scene = load_scene(args.scene or "pillars")
    species = load_species(args.species or "hoverfly")
    motion = args.motion or "physics"
    _init()
    _log(f"render: {args.n} {species.name} ({motion}) in {scene.name} for {args.seconds} s "
         f"-> {args.out}/")
    if motion == "physics":
        from taichi_insect.render.flight import simulated_flight

        shapes, traj, flight = simulated_flight(scene, species, args.n, args.seconds, args.fps,
                                                seed=args.seed, progress=not args.no_progress, wind=wind)
    else:
        if wind is not None:
            raise ValueError("render: --motion kinematic draws straight lines, which no wind moves; "
                             "leave --wind out or use --motion physics")
        shapes, traj = straight_flight(scene, species, args.n, args.seconds, args.fps, seed=args.seed)
        flight = {"flight": "open-loop straight line at the species' mean speed (kinematic stand-in)"}
    field = flight.pop("wind_field", None)
    probe = _probe(wind, field)
    result = render_trajectory(scene, shapes, traj, Path(args.out), width=args.width, height=args.height,
                               fps=args.fps, view=args.view, trails=not args.no_trails,
                               insect_scale=args.insect_scale, progress=not args.no_progress, wind=probe)
    flight["wind"] = wind
    result.update({"scene": scene.name, "species": species.name, "n": args.n, "seconds": args.seconds,
                   **flight})
    return _report_render(args, result)


def _wind_table(text):
    """The --wind table (a dict), checked by building it; None without --wind."""
    if text is None:
        return None
    import json

    from taichi_insect.wind import build_wind

    try:
        table = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"render: --wind must be a JSON table such as '{{\"kind\": \"turbulence\"}}'; "
                         f"{e}") from None
    build_wind(table, 1)  # refuses a bad table, naming the field
    return table


def _probe(table, field, state: dict | None = None):
    """A WindProbe of insect 0's air (None in still air): the arrows the frames draw. state: the
    field's per-insect state to read (default its current one; `render --policy` gives the state
    at the first step, before an autoreset redrew insect 0's wind)."""
    if table is None or field is None or not field.nonzero:
        return None
    from taichi_insect.wind.probe import WindProbe

    return WindProbe(table, field.state_dict() if state is None else state, 0)


def _render_policy(args, wind=None) -> int:
    """`render --policy CKPT`: the insects flown by a trained policy in its own env, task and
    scene (`fly_policy`, the demo's swarm flight), each one episode, then frozen where it ended."""
    from pathlib import Path

    from taichi_insect.physics.species import load_species
    from taichi_insect.render.render import render_trajectory
    from taichi_insect.rl.eval.swarm import fly_policy, swarm_trajectory, target_markers
    from taichi_insect.rl.ppo import checkpoint as ckpt

    if args.motion == "kinematic":
        raise ValueError("render: --motion kinematic draws straight lines; with --policy the policy flies "
                         "the insects (leave --motion out)")
    path = ckpt.resolve(args.policy)  # a missing file: DataFileError before Taichi starts
    expected = load_species(args.species).name if args.species else None
    _init()
    _log(f"render: {args.n} insects flown by {path} for {args.seconds} s -> {args.out}/")
    res = fly_policy(path, scene=args.scene, insects=args.n, seconds=args.seconds, seed=args.seed,
                     species=expected, frame_period_s=1.0 / args.fps, progress=not args.no_progress,
                     env_overrides=None if wind is None else {"simulation": {"wind": wind}})
    flight = res["flights"][0]
    shapes, traj = swarm_trajectory(res)
    from taichi_insect.rl.env.world import wind_config

    flown = wind_config(flight.env.config, flight.env.scene)
    result = render_trajectory(flight.env.scene, shapes, traj, Path(args.out), width=args.width,
                               height=args.height, fps=args.fps, view=args.view, trails=not args.no_trails,
                               insect_scale=args.insect_scale, goals=flight.env.task.absolute,
                               targets=target_markers(flight),
                               progress=not args.no_progress,
                               wind=_probe(flown, flight.env.wind, flight.wind_state))
    result["wind"] = flown
    result.update({"scene": flight.env.scene.name, "species": flight.name, "n": args.n,
                   "seconds": args.seconds, "flight": "simulated, policy", "policy": str(path),
                   "task": flight.task, "scene_from": "--scene" if args.scene else "policy",
                   "outcome": res["metrics"]["species"][flight.name],  # made strict by emit
                   "display_note": "poses between control steps are interpolated for display"})
    return _report_render(args, result)


def _report_render(args, result: dict) -> int:
    from pathlib import Path

    frames = result.pop("frames")
    result["frames_dir"] = str(Path(args.out) / "frames")
    result["first_frame"] = frames[0] if frames else None
    _emit(args, result, f"wrote {len(frames)} frames, {result['video']}, {result['depth_mosaic']}")
    return 0


QUICK_CAMERA_BENCH = {"insects": [4], "obstacles": [10, 100], "resolution": 16, "min_time": 0.05,
                      "swarm": [64], "swarm_repeats": 1}
"""`bench camera --quick` (a smoke test, as the other benchmarks' --quick): the settings it uses
for every option not given on the command line."""


def add_bench_arguments(p):
    """The camera benchmark's options; None marks "not given", filled by the full or the --quick
    defaults in `run_camera_bench`."""
    p.add_argument("--insects", type=int, nargs="+", help="insects per camera batch (default 64 1024)")
    p.add_argument("--obstacles", type=int, nargs="+", help="obstacle counts (default 10 100 1000 10000)")
    p.add_argument("--resolution", type=int, help="pixels per image side (default 64)")
    p.add_argument("--min-time", type=float, help="seconds timed per configuration (default 0.5)")
    p.add_argument("--no-brute", action="store_true", help="skip the brute-force reference")
    p.add_argument("--swarm", type=int, nargs="*",
                   help="insects in one world seeing each other, timed against the camera without them "
                        "(default 256 1024 4096; none given: skip)")
    p.add_argument("--swarm-repeats", type=int, help="alternating renders timed per swarm (default 3)")
    p.add_argument("--quick", action="store_true",
                   help="small sizes (smoke test): 4 insects, 10 and 100 obstacles, 16 x 16 pixels")
    p.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)
    p.add_argument("--json", action="store_true")


def run_camera_bench(args) -> int:
    from taichi_insect.apps.bench_scenes import camera_bench

    full = {"insects": [64, 1024], "obstacles": [10, 100, 1000, 10000], "resolution": 64, "min_time": 0.5,
            "swarm": [256, 1024, 4096], "swarm_repeats": 3}
    defaults = QUICK_CAMERA_BENCH if args.quick else full
    chosen = {k: getattr(args, k) if getattr(args, k) is not None else v for k, v in defaults.items()}
    _init("f32")
    result = camera_bench(counts=tuple(chosen["obstacles"]), insects=tuple(chosen["insects"]),
                          resolution=chosen["resolution"],
                          min_time_s=chosen["min_time"], brute=not args.no_brute, log=_log,
                          progress=not args.no_progress, swarm=tuple(chosen["swarm"]),
                          swarm_repeats=chosen["swarm_repeats"])
    lines = []
    for r in result["rows"]:
        acc = ", ".join(f"N={n}: {v:.3g}" for n, v in r["accelerated_rays_per_s"].items())
        bf = (f"; brute {r['brute_force_rays_per_s']:.3g} on {r['brute_force_insects']} insects"
              if "brute_force_rays_per_s" in r else "")
        lines.append(f"{r['obstacles']:6d} obstacles: accelerated rays/s {acc}{bf}")
    for r in result.get("insects_in_view", {}).get("rows", []):
        lines.append(f"{r['insects']:6d} insects in view ({r['box']}): {r['with_over_without']:.3g} x the "
                     f"camera without them")
    _emit(args, result, "\n".join(lines))
    return 0


def run_export_flight(args) -> int:
    """Fly insects in a scene (open-loop at trim, or kinematic straight lines) at a frame rate
    that resolves the wingbeat, and write the flight as an animated glTF 2.0 .glb."""
    import math
    from pathlib import Path

    from taichi_insect.physics.species import load_species
    from taichi_insect.render.gltf import write_glb
    from taichi_insect.render.poses import straight_flight
    from taichi_insect.scenes.scene import load_scene

    out = Path(args.out)
    if out.suffix != ".glb":
        raise ValueError(f"export-flight: --out must name a .glb file; got {out}")
    if args.trajectory:  # a saved flight (demo: out/demo/flight.npz)
        from taichi_insect.render.poses import load_flight

        shapes, traj, scene_name = load_flight(args.trajectory)
        scene = load_scene(args.scene or scene_name) if (args.scene or scene_name) else None
        result = write_glb(out, shapes, traj, scene, name=Path(args.trajectory).stem)
        _emit(args, result, f"wrote {result['glb']}: {result['insects']} insects, "
              f"{result['frames']} keyframes")
        return 0
    if args.n < 1 or not (math.isfinite(args.seconds) and args.seconds > 0) \
            or not (math.isfinite(args.fps) and 0 < args.fps <= 20000):
        raise ValueError("export-flight: need -n >= 1, --seconds finite > 0 and --fps in (0, 20000]")
    if args.n * args.seconds * args.fps > 2 * 10**6:
        raise ValueError("export-flight: -n x --seconds x --fps must be at most 2 x 10^6 keyframes")
    scene = load_scene(args.scene or "pillars")
    species = load_species(args.species)
    _init()
    if args.motion == "physics":
        from taichi_insect.render.flight import simulated_flight

        shapes, traj, _ = simulated_flight(scene, species, args.n, args.seconds, args.fps, seed=args.seed)
    else:
        shapes, traj = straight_flight(scene, species, args.n, args.seconds, args.fps, seed=args.seed)
    result = write_glb(out, shapes, traj, scene, name=f"{species.name} in {scene.name}")
    result["frames_per_wingbeat"] = args.fps / species.baseline_frequency_hz
    _emit(args, result, f"wrote {result['glb']}: {result['insects']} insects, {result['wings']} wings, "
          f"{result['frames']} keyframes ({result['frames_per_wingbeat']:.3g} per wingbeat), "
          f"{result['obstacles']} obstacles, {result['bytes']} bytes")
    return 0


def add_commands(subparsers) -> None:
    """Register `render` and `scene` on the main parser's subparsers (`bench camera` is
    registered by taichi_insect.apps.cli with `add_bench_arguments` and `run_camera_bench`)."""
    rp = subparsers.add_parser("render", help="fly insects in a scene (open loop, or a trained --policy); "
                               "write PNGs, MP4, mosaic")
    rp.add_argument("--policy", metavar="CHECKPOINT", help="fly the insects under this trained policy "
                    "(checkpoint file or run dir) in its own env, task and scene")
    rp.add_argument("--scene", default=None, help="built-in scene name or path to a TOML file (default "
                    "pillars; with --policy the policy's own, which this overrides)")
    rp.add_argument("--species", default=None, help="built-in species name or path (default hoverfly; "
                    "with --policy the policy's, and another is refused)")
    rp.add_argument("-n", type=int, default=4, help="number of insects")
    rp.add_argument("--seconds", type=float, default=1.0)
    rp.add_argument("--fps", type=float, default=30.0)
    rp.add_argument("--width", type=int, default=640)
    rp.add_argument("--height", type=int, default=360)
    rp.add_argument("--view", choices=("follow", "overview"), default="follow")
    rp.add_argument("--insect-scale", type=float, default=1.0, help="draw insects enlarged (1 = true size)")
    rp.add_argument("--no-trails", action="store_true")
    rp.add_argument("--seed", type=int, default=0)
    rp.add_argument("--motion", choices=("physics", "kinematic"), default=None,
                    help="physics (default): the simulator flies them open-loop at trim; kinematic: "
                         "straight lines (not with --policy)")
    rp.add_argument("--wind", metavar="TABLE", default=None,
                    help='the insects fly in this wind table (JSON, docs/wind.md), e.g. \'{"kind": '
                         '"turbulence"}\'; with --policy it replaces the policy env\'s wind. The air '
                         'is drawn as arrows (with --policy, the env\'s own wind is drawn too)')
    rp.add_argument("--out", default="out/render")
    rp.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)
    rp.add_argument("--json", action="store_true")
    rp.set_defaults(func=run_render)

    ep = subparsers.add_parser("export-flight", help="fly insects in a scene and write an animated glTF 2.0 "
                               ".glb (Blender, Unity)")
    ep.add_argument("--trajectory", default=None, help="a saved flight (.npz, as `demo` writes) to convert "
                    "instead of flying a new one")
    ep.add_argument("--scene", default=None,
                    help="built-in scene name or path (default pillars, or the saved flight's)")
    ep.add_argument("--species", default="hoverfly", help="built-in species name or path")
    ep.add_argument("-n", type=int, default=4, help="number of insects")
    ep.add_argument("--seconds", type=float, default=0.1)
    ep.add_argument("--fps", type=float, default=4000.0,
                    help="keyframes per second (resolve the wingbeat: about 20 per wingbeat at the default)")
    ep.add_argument("--seed", type=int, default=0)
    ep.add_argument("--motion", choices=("physics", "kinematic"), default="physics")
    ep.add_argument("--out", default="out/flight.glb")
    ep.add_argument("--json", action="store_true")
    ep.set_defaults(func=run_export_flight)

    sp = subparsers.add_parser("scene", help="list built-in scenes or show one")
    sp.add_argument("action", choices=("list", "show"))
    sp.add_argument("name", nargs="?", help="scene name or path to a TOML file")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=run_scene)
