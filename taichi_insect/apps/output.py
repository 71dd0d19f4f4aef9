"""What every command prints: its result on stdout (strict JSON with --json, else its text) and
its notes on stderr (below a progress bar that is showing), so that stdout holds only the result."""

from __future__ import annotations

from taichi_insect import jsonio
from taichi_insect.progress import write


def emit(args, result: dict, text: str) -> None:
    """The command's result: one strict JSON object with `--json` (args.json), else `text`."""
    print(jsonio.dumps(result) if getattr(args, "json", False) else text)


def log(msg: str) -> None:
    """A note on stderr that leaves a showing progress bar intact (tqdm.write)."""
    write(msg)
