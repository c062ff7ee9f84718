"""The figures: their log and symlog axes' labels in plain text with Unicode
superscripts, on the ticks matplotlib labels; each drawn once and cut to its
ink, or, where it reaches past its canvas, in the artists' tight box."""

import matplotlib
import numpy as np
import pytest
from PIL import Image

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import font_manager  # noqa: E402
from matplotlib.ft2font import FT2Font  # noqa: E402

from lyapmj.output import figures  # noqa: E402
from lyapmj.studies import experiment  # noqa: E402


@pytest.mark.parametrize("label, plain", [
    (r"$\mathdefault{10^{-2}}$", "10⁻²"),
    (r"$\mathdefault{10^{12}}$", "10¹²"),
    (r"$\mathdefault{-10^{3}}$", "−10³"),
    (r"$\mathdefault{2\times10^{-1}}$", "2×10⁻¹"),
    (r"$\mathdefault{-5\times10^{0}}$", "−5×10⁰"),
    (r"$\mathdefault{0}$", "0"),
    (r"$\mathdefault{1}$", "1"),
    ("", ""),
    ("t", "t"),
])
def test_a_mathtext_power_reads_as_plain_text(label, plain):
    assert figures.plain_power(label) == plain


def _labels(scale, lo, hi, **kw):
    fig, ax = plt.subplots()
    ax.set_yscale(scale, **kw)
    figures._plain_powers(ax.yaxis)
    ax.set_ylim(lo, hi)
    fig.canvas.draw()
    inside = lambda ticks: [t.label1.get_text() for t in ticks if lo <= t.get_loc() <= hi and t.label1.get_text()]
    got = inside(ax.yaxis.get_major_ticks()), inside(ax.yaxis.get_minor_ticks())
    plt.close(fig)
    return got


def test_the_ticks_labelled_are_matplotlibs_in_plain_text():
    # every decade of five on a log axis; of a symlog axis, with 0 between its two sides
    assert _labels("log", 1e-3, 1e2) == (["10⁻³", "10⁻²", "10⁻¹", "10⁰", "10¹", "10²"], [])
    assert _labels("symlog", -100, 100, linthresh=1e-2) == (
        ["−10²", "−10¹", "−10⁰", "−10⁻¹", "−10⁻²", "0", "10⁻²", "10⁻¹", "10⁰", "10¹", "10²"], [])
    # under a decade: matplotlib labels some of the minor ticks too
    assert _labels("log", 0.15, 0.95) == ([], ["2×10⁻¹", "3×10⁻¹", "4×10⁻¹", "6×10⁻¹"])


def test_a_runs_figures_have_no_mathtext_and_their_font_has_every_glyph(tmp_path):
    res = experiment.run("arm-rectangle", duration=0.3, search=False, variant="real-drives")
    drawn = []
    close = plt.close

    def keep(fig):                                   # each figure's tick labels, before it goes
        drawn.extend(t for ax in fig.axes for a in (ax.xaxis, ax.yaxis)
                     for t in a.get_majorticklabels() + a.get_minorticklabels() if t.get_text())
        close(fig)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(figures.plt, "close", keep)
        files = figures.write_all(res, tmp_path)
    assert {f.stem for f in files} >= {"controls", "lyapunov", "margins", "torques"}
    texts = [t.get_text() for t in drawn]
    assert [t for t in texts if any(c in t for c in "⁰¹²³⁴⁵⁶⁷⁸⁹")] and not [t for t in texts if "$" in t]
    # a glyph the font lacks would be drawn as an empty box
    for t in drawn:
        has = FT2Font(font_manager.findfont(t.get_fontproperties())).get_charmap()
        assert all(ord(c) in has for c in t.get_text()), t.get_text()


def _ink_count(px):
    return int((px[..., :3] != 255).any(axis=2).sum())


def test_a_figure_is_its_canvas_cut_to_the_ink_with_a_pad_of_white(tmp_path):
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot([0, 1], [0, 1], label="a line")
    ax.set_title("a title")
    ax.legend()
    agg = fig.canvas
    (path,) = figures._save(fig, tmp_path, "f")
    canvas = np.asarray(agg.buffer_rgba())                  # as _save drew it
    png = np.asarray(Image.open(path).convert("RGBA"))
    pad = round(figures.PAD * figures.DPI)
    assert _ink_count(png) == _ink_count(canvas) > 0          # nothing cut off
    ink = (png[..., :3] != 255).any(axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    assert (rows[0], cols[0]) == (pad, pad)
    assert (png.shape[0] - 1 - rows[-1], png.shape[1] - 1 - cols[-1]) == (pad, pad)
    assert png.shape[0] < canvas.shape[0] and png.shape[1] < canvas.shape[1]


@pytest.mark.parametrize("anchor", [1.02, 1.6], ids=["across the edge", "wholly past it"])
def test_a_figure_drawn_past_its_canvas_takes_the_artists_tight_box(tmp_path, anchor):
    def outside():
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot([0, 1], [0, 1], label="a line whose legend is right of the axes")
        ax.legend(loc="upper left", bbox_to_anchor=(anchor, 1.0))
        return fig
    (path,) = figures._save(outside(), tmp_path, "f")
    got = np.asarray(Image.open(path).convert("RGBA"))
    # the legend kept: wider than the canvas, and its text's ink right of the axes' frame
    assert got.shape[1] > 5 * figures.DPI
    right = (got[:, round(4.6 * figures.DPI):, :3] != 255).any(axis=2).sum()
    assert right > 200
    tight = outside()
    tight.savefig(tmp_path / "tight.png", dpi=figures.DPI, bbox_inches="tight", pad_inches=figures.PAD)
    plt.close(tight)
    assert np.array_equal(got, np.asarray(Image.open(tmp_path / "tight.png").convert("RGBA")))
