"""MP4 video that plays everywhere: H.264 (yuv420p) through PyAV, which bundles FFmpeg's
libraries and its libx264 encoder; when PyAV or the encoder is missing, OpenCV's `mp4v`
(MPEG-4 part 2, which many browsers and players do not play), with a message saying so."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


class VideoWriter:
    """Frames (H, W, 3) uint8 BGR (OpenCV's order, as the renderer writes) -> `path`.

    `codec` after opening: "h264" or "mp4v". Odd widths and heights are padded by one black
    pixel (H.264 in yuv420p needs even sizes).
    """

    def __init__(self, path, fps: float, width: int, height: int, crf: int = 20):
        from taichi_insect.atomic import temporary_path

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temporary_path(self.path)  # the frames go here; `close` renames it to `path`
        self.width, self.height = int(width), int(height)
        self.even = (self.width + self.width % 2, self.height + self.height % 2)
        self._av = self._cv = None
        try:
            import av
        except ImportError:
            self._fallback(fps, "PyAV is not installed (pip install av)")
            return
        try:
            self._av = av.open(str(self._tmp), mode="w")
            self._stream = self._av.add_stream("libx264", rate=round(float(fps)) or 1)
            self._stream.width, self._stream.height = self.even
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": str(int(crf)), "preset": "veryfast", "movflags": "+faststart"}
            self.codec = "h264"
        except Exception as exc:  # an FFmpeg build without libx264
            if self._av is not None:
                self._av.close()
                self._av = None
            self._fallback(fps, f"no H.264 encoder ({type(exc).__name__}: {exc})")

    def _fallback(self, fps, why: str):
        import cv2

        print(f"video: {why}; writing {self.path.name} as mp4v, which some players do not play",
              file=sys.stderr)
        self._cv = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps),
                                   (self.width, self.height))
        self.codec = "mp4v"

    def write(self, bgr: np.ndarray):
        if self._cv is not None:
            self._cv.write(bgr)
            return
        import av

        frame = np.zeros((self.even[1], self.even[0], 3), np.uint8)
        frame[: self.height, : self.width] = bgr[..., ::-1]
        for packet in self._stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
            self._av.mux(packet)

    def close(self):
        """Finish the file and move it to `path` (atomically: a reader never finds a part)."""
        from taichi_insect.atomic import produce_atomically

        if self._cv is None and self._av is None:
            return
        try:  # the frames are already in the temporary file: finishing it is all that is left
            produce_atomically(self.path, self._finish)
        finally:
            self._av = self._cv = None

    def abort(self):
        """Drop the frames written so far: `path` keeps its previous content (or stays absent)."""
        try:
            if self._cv is not None:
                self._cv.release()
            elif self._av is not None:
                self._av.close()
        finally:
            self._av = self._cv = None
            self._tmp.unlink(missing_ok=True)

    def _finish(self, tmp):
        assert tmp == self._tmp, (tmp, self._tmp)  # the same temporary_path of the same process
        if self._cv is not None:
            self._cv.release()
        else:
            for packet in self._stream.encode():
                self._av.mux(packet)
            self._av.close()
