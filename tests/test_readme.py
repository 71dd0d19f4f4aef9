"""The README's promises: every `taichi-insect` command it shows runs (at a tiny size), and the
relative links of the README and of docs/ resolve.

Each line that starts with `taichi-insect ` in a ```bash block of README.md is run as a user
would run it (`python -m taichi_insect ...` in a subprocess, from the repository root), with
the extra arguments of its entry in `TINY` appended (argparse keeps an option's last value, so
`--episodes 2` after `--episodes 64` wins) and every output option pointed into `tmp_path`. A
command whose subcommand has no entry in `TINY` fails: a new README command needs a tiny size
here before it can ship. Commands that read `../shared` skip when it is absent.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
OUTPUT_OPTIONS = ("--out", "--run-dir")
TIMEOUT_S = 300


@dataclass(frozen=True)
class Tiny:
    """How a subcommand shrinks for the test."""

    extra: tuple[str, ...] = ()
    """Arguments appended to the README's command."""
    output: tuple[str, str] | None = None
    """(option, name): the output option, set to tmp_path/name when the command gives none."""


TINY: dict[str, Tiny] = {
    "species": Tiny(),
    "scene": Tiny(),
    "trim": Tiny(),  # a few seconds as it stands
    "render": Tiny(("-n", "2", "--seconds", "0.05", "--fps", "20", "--width", "64", "--height", "36"),
                   output=("--out", "render")),
    "export-flight": Tiny(("-n", "2", "--seconds", "0.01", "--fps", "400"), output=("--out", "flight.glb")),
    "fit-wingbeat": Tiny(output=("--out", "fit_wingbeat")),
    "eval": Tiny(("--episodes", "2")),
    "export": Tiny(output=("--out", "export")),
    # a real run of every stage at a tiny size (the appended --set win over the README's own)
    "train --preset": Tiny(("--set", "stages.*.env.num_envs=2", "--set", "stages.*.ppo.num_steps=4",
                            "--set", "stages.*.ppo.total_timesteps=8", "--set", "network.hidden=[16,16]",
                            "--no-progress"), output=("--run-dir", "run")),
}


def readme_commands(text: str) -> list[str]:
    """The `taichi-insect ...` lines of the ```bash blocks, continuation lines joined."""
    commands = []
    for block in re.findall(r"^```bash[ \t]*\n(.*?)^```", text, flags=re.S | re.M):
        for line in re.sub(r"\\\n", " ", block).splitlines():
            line = line.strip()
            if line.startswith("taichi-insect "):
                commands.append(line)
    return commands


def subcommand(argv: list[str]) -> str:
    """The key of `TINY` for a command's arguments (after `taichi-insect`)."""
    if argv[0] == "train" and any(a == "--preset" or a.startswith("--preset=") for a in argv):
        return "train --preset"
    return argv[0]


def tiny_argv(argv: list[str], tiny: Tiny, tmp_path: Path) -> list[str]:
    """The command with its outputs in tmp_path and its tiny-size arguments appended."""
    out = list(argv)
    seen = set()
    for i, arg in enumerate(out):
        opt, eq, value = arg.partition("=")
        if opt in OUTPUT_OPTIONS and eq:
            out[i] = f"{opt}={tmp_path / Path(value).name}"
            seen.add(opt)
        elif arg in OUTPUT_OPTIONS and i + 1 < len(out):
            out[i + 1] = str(tmp_path / Path(out[i + 1]).name)
            seen.add(arg)
    if tiny.output and tiny.output[0] not in seen:
        out += [tiny.output[0], str(tmp_path / tiny.output[1])]
    extra = list(tiny.extra)
    for i, arg in enumerate(extra):
        is_flag = arg.startswith("--") and (i + 1 == len(extra) or extra[i + 1].startswith("-"))
        if not (is_flag and arg in out):  # a flag the README already shows (--dry-run) stays single
            out.append(arg)
    return out


COMMANDS = readme_commands(README.read_text(encoding="utf-8"))


def test_readme_shows_commands_and_stays_a_front_page():
    assert len(COMMANDS) >= 5, COMMANDS
    assert len(README.read_bytes()) < 8000, "README.md is the front page: move detail into docs/"


IDS = [" ".join(shlex.split(c, comments=True)[1:])[:70] for c in COMMANDS]


@pytest.mark.parametrize("command", COMMANDS, ids=IDS)
def test_readme_command_runs_at_a_tiny_size(command, tmp_path):
    argv = shlex.split(command, comments=True)[1:]
    key = subcommand(argv)
    if key not in TINY:
        pytest.fail(f"README command {command!r}: subcommand {key!r} has no tiny-size entry in "
                    f"tests/test_readme.py TINY; add one (extra arguments that make it run in seconds)")
    for arg in argv:
        if arg.startswith("../shared") and not (ROOT / arg).exists():
            pytest.skip(f"needs {arg} (../shared lives beside the checkout)")
    tiny = TINY[key]
    run_argv = tiny_argv(argv, tiny, tmp_path)
    env = dict(os.environ)
    env.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("TAICHI_INSECT_ARCH", "cpu")
    proc = subprocess.run([sys.executable, "-m", "taichi_insect", *run_argv], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    shown = " ".join(shlex.quote(a) for a in run_argv)
    assert proc.returncode == 0, (f"`taichi-insect {shown}` exited {proc.returncode}\n"
                                  f"stderr (tail):\n{proc.stderr[-3000:]}\n"
                                  f"stdout (tail):\n{proc.stdout[-1000:]}")
    if "--json" in run_argv or "--dry-run" in run_argv:
        try:
            json.loads(proc.stdout)
        except json.JSONDecodeError as exc:
            pytest.fail(f"`taichi-insect {shown}` should print one JSON object on stdout ({exc}):\n"
                        f"{proc.stdout[-2000:]}")
    if "--dry-run" not in run_argv:
        for opt in OUTPUT_OPTIONS:
            if opt in run_argv:
                written = Path(run_argv[run_argv.index(opt) + 1])
                assert written.exists(), f"`taichi-insect {shown}` wrote nothing at {written}"


def _slug(heading: str) -> str:
    """GitHub's anchor for a markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    return {_slug(h) for h in re.findall(r"^#{1,6} (.+)$", text, flags=re.M)}


PAGES = [README, *sorted(DOCS.glob("*.md"))]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_relative_links_resolve(page):
    text = re.sub(r"^```.*?^```", "", page.read_text(encoding="utf-8"), flags=re.S | re.M)
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            broken.append(f"{target} (no heading with that anchor)")
    assert not broken, f"{page.relative_to(ROOT)}: broken links: {broken}"
