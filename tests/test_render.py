"""Headless video: a short run renders off-screen (EGL or OSMesa, on a CPU) and
reads back with the expected frames; a machine without OpenGL gets one line."""

import imageio_ffmpeg
import mediapy
import numpy as np
import pytest

from lyapmj import cli
from lyapmj.studies import experiment
from lyapmj.output import render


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


def test_a_poster_beside_the_video_is_its_last_frame(clip):
    info, frames = clip
    poster = mediapy.read_image(info["poster"])
    assert info["poster"].endswith("video-poster.png") and poster.shape == frames[-1].shape
    assert np.abs(poster.astype(int) - frames[-1]).mean() < 4       # the video's compression, no more


def test_each_frame_carries_its_caption_and_the_last_second_the_verdicts():
    """The overlay is drawn where it is asked for: the title and time top
    left, the key bottom left, the verdicts top right."""
    import mujoco
    res = experiment.run("arm-wall", duration=0.05, search=False)
    view = render.View(res.scene, res.scenario.q0, 640, 480)      # the videos' default size
    try:
        d = res.scene.data_at(res.scenario.q0)
        bare = view.frame(d).astype(int)
        G = mujoco.mjtGridPos
        verdict = render.verdict_caption(res.metrics["physics"])
        cap = view.frame(d, text=[(G.mjGRID_TOPLEFT, "arm-wall / thesis / physics\nt = 0.00", ""),
                                  (G.mjGRID_TOPRIGHT, verdict, "")]).astype(int)
    finally:
        view.close()
    assert verdict.count("\n") == 3 and "target-" in verdict    # 7 marks, three a line
    changed = np.abs(cap - bare).sum(axis=2) > 0
    assert changed[:30, :100].any() and changed[:30, -60:].any()      # both corners written
    assert not changed[-60:, :].any()                                  # and nothing else
    # the title and the verdicts stay apart, even on a 320-pixel frame
    top = changed[:20].any(axis=0)                                   # the columns the top rows' text touches
    assert top[:50].any() and top[-50:].any() and not top[50:-50].all(), "the title runs into the verdicts"


def test_views_alive_together_each_draw_their_own_picture():
    """Two views drawn in turn (two environments rendering), and a view made
    while a closed one is still referenced: each picture is the one its view
    draws alone. (Each view draws in its own GL context, and frees its GL
    objects in it.)"""
    a, b = (experiment.run(n, duration=0.05, search=False) for n in ("arm-wall", "arm-rectangle"))

    def alone(res, w, h):
        v = render.View(res.scene, res.scenario.q0, w, h)
        try:
            return v.frame(res.scene.data_at(res.scenario.q0)).copy()
        finally:
            v.close()

    want_a, want_b = alone(a, 320, 240), alone(b, 200, 160)
    va, vb = render.View(a.scene, a.scenario.q0, 320, 240), render.View(b.scene, b.scenario.q0, 200, 160)
    try:
        for _ in range(2):
            assert np.array_equal(va.frame(a.scene.data_at(a.scenario.q0)), want_a)
            assert np.array_equal(vb.frame(b.scene.data_at(b.scenario.q0)), want_b)
    finally:
        va.close()
    kept = va                                     # closed, still referenced; collected later
    vc = render.View(a.scene, a.scenario.q0, 320, 240)
    try:
        del kept, va
        assert np.array_equal(vc.frame(a.scene.data_at(a.scenario.q0)), want_a)
        assert np.array_equal(vb.frame(b.scene.data_at(b.scenario.q0)), want_b)
    finally:
        vc.close()
        vb.close()
