"""Video output: H.264 through PyAV that decodes back frame for frame; the mp4v fallback says why."""

import sys

import numpy as np
import pytest

from taichi_insect.render.video import VideoWriter


def _frames(n, w, h):
    """Smooth colour gradients moving one pixel a frame (a renderer's kind of picture)."""
    y, x = np.mgrid[0:h, 0:w]
    out = []
    for k in range(n):
        img = np.stack([(x + k) * 255 / (w + n), y * 255 / h, 255 - (x + y) * 255 / (w + h)], -1)
        out.append(img.astype(np.uint8))
    return out


def test_h264_video_decodes_back_with_every_frame(tmp_path):
    av = pytest.importorskip("av", reason="PyAV not installed (pip install -e .)")
    path = tmp_path / "v.mp4"
    w = VideoWriter(path, 25.0, 31, 17)  # odd sizes are padded to even
    frames = _frames(12, 31, 17)
    for f in frames:
        w.write(f)
    w.close()
    assert w.codec == "h264"
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264" and (stream.width, stream.height) == (32, 18)
        decoded = [fr.to_ndarray(format="rgb24") for fr in c.decode(stream)]
    assert len(decoded) == len(frames)
    assert [q.name for q in tmp_path.iterdir()] == ["v.mp4"]  # written beside, renamed at close

    def err(a, b):
        return np.abs(decoded[a][:17, :31].astype(float) - frames[b][..., ::-1]).mean()

    # lossy (crf 20, 4:2:0 chroma on a tiny picture), but each frame is its own picture, in order
    for k in (0, 5, 11):
        assert err(k, k) < 10.0 and err(k, k) < err(k, (k + 4) % len(frames))


def test_without_pyav_the_writer_falls_back_to_mp4v_and_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "av", None)  # import av raises ImportError
    path = tmp_path / "v.mp4"
    w = VideoWriter(path, 25.0, 32, 18)
    for f in _frames(3, 32, 18):
        w.write(f)
    w.close()
    assert w.codec == "mp4v" and path.stat().st_size > 0
    assert "PyAV is not installed" in capsys.readouterr().err
    assert [q.name for q in tmp_path.iterdir()] == ["v.mp4"]


def test_a_video_is_not_at_its_path_until_it_is_closed(tmp_path):
    pytest.importorskip("av", reason="PyAV not installed (pip install -e .)")
    path = tmp_path / "v.mp4"
    path.write_bytes(b"the previous video")
    w = VideoWriter(path, 25.0, 32, 18)
    for f in _frames(3, 32, 18):
        w.write(f)
    assert path.read_bytes() == b"the previous video"  # a reader meanwhile finds the old file whole
    w.close()
    w.close()  # a second close does nothing
    assert path.read_bytes()[4:8] == b"ftyp" and [q.name for q in tmp_path.iterdir()] == ["v.mp4"]
