"""Headless video: a short run renders off-screen (EGL or OSMesa, on a CPU) and
reads back with the expected frames; a machine without OpenGL gets one line."""

import imageio_ffmpeg
import mediapy
import numpy as np
import pytest

from lyapmj import cli, experiment, render


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    res = experiment.run("arm-moving-obstacle", duration=0.5, search=False)
    out = tmp_path_factory.mktemp("video") / "video.mp4"
    info = render.video(res, out, width=320, height=240, fps=20)
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return info, mediapy.read_video(out)


def test_video_reads_back_with_the_expected_frames_and_size(clip):
    info, frames = clip
    assert info["frames"] == 11                       # t = 0, 0.05, ..., 0.5 at 20 fps
    assert frames.shape == (11, 240, 320, 3)
    assert info["backend"] in ("egl", "osmesa")


def test_frames_are_not_all_alike(clip):
    _, frames = clip
    diffs = [np.abs(frames[i].astype(int) - frames[0]).mean() for i in range(1, len(frames))]
    assert max(diffs) > 0.5                           # the circle moves 1 unit in 0.5 s
    assert frames[0].std() > 10                       # not a blank frame


def test_speedup_and_fps_set_the_frame_count(tmp_path):
    res = experiment.run("arm-wall", duration=1.0)
    info = render.video(res, tmp_path / "v.mp4", width=160, height=120, fps=10, speedup=2.0)
    assert info["frames"] == 6                        # 1 unit at 2x is 0.5 s of video: 0, 0.2, ..., 1.0


def _no_gl(monkeypatch):
    def fail(name):
        raise ImportError(f"cannot load {name}")
    monkeypatch.setattr(render, "_backend", fail)


def test_without_opengl_the_error_names_what_is_missing(monkeypatch):
    _no_gl(monkeypatch)
    with pytest.raises(render.RenderError) as e:
        render.gl_context(64, 64)
    msg = str(e.value)
    assert "egl" in msg and "osmesa" in msg and "libegl1" in msg and "\n" not in msg


def test_cli_video_without_opengl_is_one_line_and_writes_nothing(monkeypatch, tmp_path, capsys):
    _no_gl(monkeypatch)
    out = tmp_path / "out"
    assert cli.main(["run", "arm-wall", "--duration", "0.1", "--video", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no off-screen OpenGL" in err[0]
    assert not out.exists()
