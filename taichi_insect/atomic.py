"""Atomic file writes: a reader of a checkpoint, result, table or figure finds either the whole
previous file or the whole new one, never a part (an interrupted run, a full disk).

The content goes to a temporary file beside the target (same folder, so the same file system),
is flushed and fsynced, and is then renamed over the target with `os.replace`, which POSIX makes
atomic. On any error the temporary file is removed and the target keeps its previous content.
The temporary name carries the process id, so ranks of a distributed run never share one.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Callable


def temporary_path(path: Path) -> Path:
    """The hidden temporary file beside `path` written first: `.<stem>.tmp<pid><suffix>`, the
    suffix kept last for writers that choose the format by it (FFmpeg, OpenCV)."""
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True  # someone else's process (or no way to tell): leave its file
    return True


def remove_stale_temporaries(path) -> list[Path]:
    """Remove the temporary files of earlier writes of `path` (temporary_path:
    `.<stem>.tmp<pid><suffix>`) whose process is gone: a run killed during a save leaves one,
    which would otherwise stay forever. A live process's file (another rank's write) is kept."""
    path = Path(path)
    own = temporary_path(path).name
    pattern = re.compile(re.escape(f".{path.stem}.tmp") + r"(\d+)" + re.escape(path.suffix) + "$")
    removed = []
    if not path.parent.is_dir():
        return removed
    for p in path.parent.iterdir():
        m = pattern.match(p.name)
        if m and p.name != own and not _alive(int(m.group(1))):
            try:
                p.unlink()
                removed.append(p)
            except OSError:
                pass
    return removed


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def produce_atomically(path, produce: Callable, durable: bool = True) -> Path:
    """For writers that take a file name (FFmpeg, ONNX, glTF): `produce(tmp)` writes the
    temporary file, which is then fsynced (unless not `durable`) and renamed over `path`. On any
    error the temporary file is removed and `path` keeps its previous content."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_path(path)
    try:
        produce(tmp)
        if durable:
            _fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_atomically(path, write: Callable, binary: bool = False) -> Path:
    """Write `path` through `write(fh)`, fh an open file (bytes when `binary`, else UTF-8 text),
    atomically as the module says; the parent folders are made. Returns the path."""
    text_options = {} if binary else {"encoding": "utf-8", "newline": ""}

    def produce(tmp):
        with open(tmp, "wb" if binary else "w", **text_options) as fh:
            write(fh)
    return produce_atomically(path, produce)


def write_text(path, text: str) -> Path:
    return write_atomically(path, lambda fh: fh.write(text))


def write_json(path, obj, **dumps_options) -> Path:
    """`obj` as strict JSON (`jsonio.dumps`: NaN and inf as null, never bare NaN), written
    atomically (indent 2 unless given), with a final newline."""
    from taichi_insect import jsonio

    dumps_options.setdefault("indent", 2)
    return write_text(path, jsonio.dumps(obj, **dumps_options) + "\n")


def save_figure(fig, path, **savefig_options) -> Path:
    """A matplotlib figure saved atomically; the format comes from the target's suffix."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    return write_atomically(path, lambda fh: fig.savefig(fh, format=fmt, **savefig_options), binary=True)


def save_image(path, image, durable: bool = True) -> Path:
    """An image array (H, W[, 3]) uint8, BGR as OpenCV keeps it, encoded by the target's suffix
    (.png, .jpg) and written atomically; `durable` False skips the fsync (a video's frames)."""
    import cv2

    path = Path(path)
    try:
        ok, data = cv2.imencode(path.suffix or ".png", image)
    except cv2.error:  # no encoder for the suffix
        ok = False
    if not ok:
        raise ValueError(f"{path}: OpenCV cannot encode an image of shape {image.shape} as {path.suffix!r}")
    return produce_atomically(path, lambda tmp: tmp.write_bytes(data.tobytes()), durable=durable)
