"""Thesis-style figures of a run, drawn again from physics (Ali (2006)'s are lost):

* ``snapshots_<engine>``: the robot at its first five configurations
  ``snapshot_every`` time units apart and at the end, over the workspace and
  its obstacles (Figures 2.2, 2.5, 3.1);
* ``controls``: u_j(t) per engine (Figures 2.3, 2.6, 3.2, 3.3);
* ``lyapunov``: V(t) on a log scale, increases marked;
* ``margins``: every W_i(t) and every clearance, with the contact threshold;
* ``path``: the end-effector in physics against the kinematic reference;
* ``torques``: where the drive declares a torque limit, per actuator the
  physics run drives, the force its joint got and, where the step was
  clamped, what the servo asked, against that limit
  (lyapmj.judge.metrics.drive_metrics);
* ``clearance_variants``: per scenario, the least clearance of the pairs that
  are not intended contacts over time, every variant and engine on one axis
  (the thesis and whole-body variants side by side).

Each is written as PNG, and with ``--svg`` as SVG too. Matplotlib runs headless (Agg).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
# SVG text as text, not one path per glyph: smaller files, written in half the time
matplotlib.rcParams["svg.fonttype"] = "none"
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches, ticker  # noqa: E402
from matplotlib.text import Text  # noqa: E402
from matplotlib.transforms import Bbox  # noqa: E402

from lyapmj import physics  # noqa: E402
from lyapmj.judge.metrics import V_RISE_TOL, drive_demands  # noqa: E402

ENGINE_STYLE = {"kinematic": dict(ls="--", lw=1.2), "physics": dict(ls="-", lw=1.2)}


MAX_POINTS = 1000      # per line (about a point per pixel): a 40 000-step physics run would make a 10 MB SVG


def _thin(t, *series):
    """Evenly spaced samples plus each series' minimum and maximum (a brief
    contact must stay visible)."""
    n = len(t)
    if n <= MAX_POINTS:
        return (t, *series)
    keep = set(np.linspace(0, n - 1, MAX_POINTS).astype(int).tolist())
    for y in series:
        y2 = y.reshape(n, -1)
        finite = np.where(np.isfinite(y2), y2, np.nan)
        for col in range(y2.shape[1]):
            if np.isfinite(finite[:, col]).any():
                keep.update((int(np.nanargmin(finite[:, col])), int(np.nanargmax(finite[:, col]))))
    idx = np.array(sorted(keep))
    return (t[idx], *[y[idx] for y in series])


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def plain_power(label: str) -> str:
    """A label of matplotlib's LogFormatterSciNotation (``$\\mathdefault{-2\\times10^{-3}}$``)
    as plain text with Unicode superscripts (``\u22122\u00d710\u207b\u00b3``). The
    formatter still decides which ticks have labels; mathtext's parser, which
    set them, cost more than every other label of a figure. Under
    ``text.usetex`` the label goes to LaTeX as it is."""
    head = r"$\mathdefault{"
    if matplotlib.rcParams["text.usetex"] or not (label.startswith(head) and label.endswith("}$")):
        return label
    body = label[len(head):-2]
    minus = "\u2212" if matplotlib.rcParams["axes.unicode_minus"] else "-"
    sign, body = (minus, body[1:]) if body.startswith("-") else ("", body)
    coeff, times, power = body.rpartition(r"\times")
    if "^{" not in power:                        # a number as %g: 0, or any below axes.formatter.min_exponent
        return sign + body
    base, exponent = power[:-1].split("^{")
    return sign + (coeff + "\u00d7" if times else "") + base + exponent.translate(_SUPERSCRIPT)


class PlainPowers(ticker.Formatter):
    """A log or symlog axis's formatter, its labels in plain text
    (plain_power); the rest is the formatter it wraps."""

    def __init__(self, inner: ticker.Formatter):
        self.inner = inner

    def set_axis(self, axis):
        super().set_axis(axis)
        self.inner.set_axis(axis)

    def set_locs(self, locs):
        self.inner.set_locs(locs)

    def __call__(self, x, pos=None):
        return plain_power(self.inner(x, pos))

    def format_data(self, value):
        return self.inner.format_data(value)

    def format_data_short(self, value):
        return self.inner.format_data_short(value)


def _plain_powers(axis):
    """The axis's LogFormatterSciNotation (a log or symlog scale's default)
    as PlainPowers; call it after setting the scale."""
    if isinstance(axis.get_major_formatter(), ticker.LogFormatterSciNotation):
        axis.set_major_formatter(PlainPowers(axis.get_major_formatter()))
    if isinstance(axis.get_minor_formatter(), ticker.LogFormatterSciNotation):
        axis.set_minor_formatter(PlainPowers(axis.get_minor_formatter()))


PNG = ("png",)


def formats(figures) -> tuple:
    """The files a figure is written as: PNG, and SVG too where ``figures``
    is "svg" (``--svg``: an SVG costs as much to write as its PNG)."""
    return ("png", "svg") if figures == "svg" else PNG


DPI = 110
PAD = 0.1           # inches of background around what is drawn


def _save(fig, out: Path, name: str, kinds=PNG) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.{k}" for k in kinds]
    # The figure drawn once; its PNG is the canvas cut to the ink, PAD of
    # background around it. A tight box from the artists (savefig's bbox_inches) costs
    # a layout pass of every label, as dear as the draw. A figure that may
    # be drawn past its canvas (ink at the edge, or a legend or a text
    # reaching out of it) takes the artists' tight box instead, once, for
    # every file; an SVG takes the box too, from the ink or the artists.
    fig.set_dpi(DPI)
    fig.canvas.draw()
    px = np.asarray(fig.canvas.buffer_rgba())
    ink = _ink(fig, px)
    pad = round(PAD * DPI)
    if ink is None:
        box = fig.get_tightbbox(fig.canvas.get_renderer()).padded(PAD)
    else:
        (top, bottom), (left, right) = ink
        h = px.shape[0]
        box = Bbox([[(left - pad) / DPI, (h - bottom - pad) / DPI], [(right + pad) / DPI, (h - top + pad) / DPI]])
    for p in paths:
        if p.suffix == ".png" and ink is not None:
            cut = np.empty((bottom - top + 2 * pad, right - left + 2 * pad, 4), np.uint8)
            cut[:] = _background(fig)
            cut[pad:-pad, pad:-pad] = px[top:bottom, left:right]
            plt.imsave(p, cut, format="png", dpi=DPI)
        else:
            fig.savefig(p, dpi=DPI, bbox_inches=box)
    plt.close(fig)
    return paths


def _background(fig) -> np.ndarray:
    """The RGBA of a canvas pixel nothing was drawn on."""
    bg = np.round(np.asarray(fig.get_facecolor()) * 255).astype(np.uint8)
    return np.array([255, 255, 255, 0], np.uint8) if bg[3] == 0 else bg     # how Agg clears a canvas with no face


def _ink(fig, px: np.ndarray):
    """((top, bottom), (left, right)): the rows and columns (ends excluded)
    of the drawn canvas ``px`` (RGBA, rows from the top) that hold its ink;
    None where the figure may go on past the canvas (its ink touches the
    edge, or a legend or a text ends outside it) or has no ink."""
    ink = (px != _background(fig)).any(axis=2)
    rows, cols = np.flatnonzero(ink.any(axis=1)), np.flatnonzero(ink.any(axis=0))
    h, w = ink.shape
    if not len(rows) or rows[0] == 0 or cols[0] == 0 or rows[-1] == h - 1 or cols[-1] == w - 1:
        return None
    renderer = fig.canvas.get_renderer()
    for a in _placed(fig):
        if a is not None and a.get_visible() and (not isinstance(a, Text) or a.get_text()):
            e = a.get_window_extent(renderer)
            if e.x0 < 0 or e.y0 < 0 or e.x1 > w or e.y1 > h:
                return None
    return (int(rows[0]), int(rows[-1]) + 1), (int(cols[0]), int(cols[-1]) + 1)


def _placed(fig):
    """The artists a figure places freely, which may lie wholly off its
    canvas: legends, titles, axis labels and texts (tick labels sit at their
    axes' edges)."""
    for ax in fig.axes:
        yield from (ax.get_legend(), ax.title, ax.xaxis.label, ax.yaxis.label, *ax.texts)
    yield from (*fig.legends, *fig.texts)


def _draw(ax, shape, **style):
    if shape["kind"] == "box":
        (cx, cy), (hx, hy) = shape["center"], shape["half"]
        ax.add_patch(patches.Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy,
                                       angle=np.degrees(shape["angle"]), rotation_point="center", **style))
    elif shape["kind"] == "circle":
        ax.add_patch(patches.Circle(shape["center"], shape["radius"], **style))
    else:
        (x0, y0), (x1, y1) = shape["ends"]
        ax.plot([x0, x1], [y0, y1], solid_capstyle="round", color=style.get("facecolor", "k"),
                alpha=style.get("alpha", 1.0), lw=max(1.5, 2 * shape["radius"] * 72 / 2.0))


def _workspace(ax, scene, qpos0, s):
    for sh in physics.shapes_2d(scene, qpos0):
        if sh["static"]:
            # walls grey, obstacles orange, the arm's non-colliding mount light grey
            color = "0.55" if sh["kind"] == "box" else "#d08a4a" if sh["collides"] else "0.75"
            _draw(ax, sh, facecolor=color, edgecolor="none", alpha=0.9)
    ax.plot(*s.target, marker="x", color="crimson", ms=10, mew=2, zorder=5, label="target")
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def _static_extent(scene, qpos0):
    """Corner points of every static shape: the walls frame the picture."""
    pts = []
    for sh in physics.shapes_2d(scene, qpos0):
        if sh["static"] and sh["collides"]:
            r = sh["half"] if sh["kind"] == "box" else np.full(2, sh.get("radius", 0.0))
            c = sh["center"] if "center" in sh else sh["ends"].mean(axis=0)
            pts += [c - r, c + r]
    return np.array(pts).reshape(-1, 2)


def _limits(ax, pts):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.03 * max(hi - lo) + 0.1
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)


def _ee(s, q):
    return s.robot.positions(q)[:, s.robot.point_names.index(s.controlled_point)]


def snapshots(res, scene, engine, out, every, kinds=PNG):
    s, tr = res.scenario, res.trajectories[engine]
    qpos = scene.qpos_along(tr)
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    _workspace(ax, scene, qpos[0], s)
    # As the thesis draws them: the first five configurations, `every` apart,
    # and the last one.
    times = np.append(tr.t[0] + every * np.arange(5), tr.t[-1])
    idx = np.unique(np.searchsorted(tr.t, times[times <= tr.t[-1]]).clip(0, len(tr.t) - 1))
    shades = np.linspace(0.25, 1.0, len(idx))
    for a, i in zip(shades, idx):
        for sh in physics.shapes_2d(scene, qpos[i], moving_only=True):
            if sh["kind"] == "capsule":
                _draw(ax, sh, facecolor="#2b59a8", alpha=a)
            else:
                _draw(ax, sh, facecolor="none", edgecolor="#d08a4a", alpha=a, lw=1)
    ee = _ee(s, _thin(tr.t, tr.q)[1])
    ax.plot(ee[:, 0], ee[:, 1], color="k", lw=0.8, label="end-effector")
    _limits(ax, np.vstack([ee, s.robot.positions(tr.q[idx]).reshape(-1, 2), [s.target],
                           _static_extent(scene, qpos[0])]))
    ax.set_title(f"{s.name} ({s.variant}), {engine}: t = 0, {every:g}, ... and {tr.t[-1]:.3g}")
    ax.legend(loc="best", fontsize=8)
    return _save(fig, out, f"snapshots_{engine}", kinds)


def controls(res, out, kinds=PNG):
    s = res.scenario
    engines = list(res.trajectories)
    fig, axes = plt.subplots(len(engines), 1, figsize=(7, 2.6 * len(engines)), sharex=True, squeeze=False)
    for ax, e in zip(axes[:, 0], engines):
        t, u = _thin(res.trajectories[e].t, res.trajectories[e].u)
        for j, name in enumerate(s.robot.velocities):
            ax.plot(t, u[:, j], lw=1, label=f"u{j + 1} ({name})")
        ax.set_yscale("symlog", linthresh=1e-2)
        ax.yaxis.get_major_locator().set_params(numticks=9)     # fifteen labels overlap on an axis this tall
        _plain_powers(ax.yaxis)
        ax.set_ylabel(f"u, {e}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2, loc="upper right")
    axes[-1, 0].set_xlabel("t")
    axes[0, 0].set_title(f"{s.name} ({s.variant}): the controllers")
    return _save(fig, out, "controls", kinds)


def lyapunov(res, out, kinds=PNG):
    s = res.scenario
    fig, ax = plt.subplots(figsize=(7, 3.2))
    fig.subplots_adjust(bottom=0.17)        # the axis's label on the canvas: drawn past it, it takes a tight box
    for e, tr in res.trajectories.items():
        rise = tr.V - np.minimum.accumulate(np.where(np.isfinite(tr.V), tr.V, np.inf))
        t, V, rise = _thin(tr.t, tr.V, rise)
        ok = np.isfinite(V) & (V > 0)
        ax.plot(t[ok], V[ok], label=e, **ENGINE_STYLE[e])
        up = ok & (rise > V_RISE_TOL * max(abs(tr.V[0]), 1.0))
        if up.any():
            ax.plot(t[up], V[up], "o", ms=3, color="crimson", label=f"{e}: V above its running minimum")
    ax.set_yscale("log")
    _plain_powers(ax.yaxis)
    ax.set_xlabel("t")
    ax.set_ylabel("V")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"{s.name} ({s.variant}): the Lyapunov function")
    return _save(fig, out, "lyapunov", kinds)


def margins(res, scene, out, kinds=PNG):
    s = res.scenario
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 6.4), sharex=True)
    names = s.potential.names
    colors = plt.cm.tab20(np.linspace(0, 1, max(len(names), 1)))
    for e, tr in res.trajectories.items():
        t, Wt, dist = _thin(tr.t, tr.W, tr.clearance)
        label = e == "physics" or len(res.trajectories) == 1          # one legend entry per curve
        for i, n in enumerate(names):
            w = np.where(Wt[:, i] > 0, Wt[:, i], np.nan)
            a1.plot(t, w, color=colors[i], label=n if label else None, **ENGINE_STYLE[e])
            bad = Wt[:, i] <= 0
            if bad.any():
                a1.plot(t[bad], np.full(bad.sum(), np.nanmin(w) if np.isfinite(w).any() else 1e-12),
                        "v", color="crimson", ms=5)
        for j, n in enumerate(scene.pair_names):
            a2.plot(t, dist[:, j], lw=0.9, label=n if label else None, ls=ENGINE_STYLE[e]["ls"])
    a1.set_yscale("log")
    _plain_powers(a1.yaxis)
    a1.set_ylabel("W_i (log; red: <= 0)")
    a1.grid(alpha=0.3, which="both")
    a1.legend(fontsize=6, ncol=6, loc="lower right")
    a2.axhline(0.0, color="crimson", lw=1.2, label="contact")
    a2.set_ylabel("signed distance")
    a2.set_xlabel("t  (dashed: kinematic, solid: physics)")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=6, ncol=4, loc="upper right")
    a1.set_title(f"{s.name} ({s.variant}): avoidance margins and clearances")
    return _save(fig, out, "margins", kinds)


def path(res, scene, out, kinds=PNG):
    s = res.scenario
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    first = next(iter(res.trajectories.values()))
    qpos0 = scene.qpos_of(first.q[0])[0]
    _workspace(ax, scene, qpos0, s)
    allpts = [[s.target]]
    for e, tr in res.trajectories.items():
        q = _thin(tr.t, tr.q)[1]
        ee = _ee(s, q)
        ax.plot(ee[:, 0], ee[:, 1], label=f"end-effector, {e}", **ENGINE_STYLE[e])
        allpts.append(ee)
        # further points the thesis draws (the platform's front point, Figures 5.3, 6.3)
        for name in s.trace:
            p = s.robot.positions(q)[:, s.robot.point_names.index(name)]
            ax.plot(p[:, 0], p[:, 1], label=f"{name}, {e}", **{**ENGINE_STYLE[e], "lw": 0.8,
                                                              "ls": ":" if e == "physics" else "-."})
            allpts.append(p)
    ax.plot(*_ee(s, first.q[:1])[0], "o", color="k", ms=4, label="start")
    _limits(ax, np.vstack(allpts + [_static_extent(scene, qpos0)]))
    ax.legend(fontsize=8)
    ax.set_title(f"{s.name} ({s.variant}): physics against the kinematic reference")
    return _save(fig, out, "path", kinds)


def _has_limits(res) -> bool:
    """Whether the run's drive declares a limit to draw a force against (a
    run on the ideal drive alone has its forces in metrics.json)."""
    d = res.scenario.physics.drive
    return any(x.torque_limit is not None for x in (d.common, *(o for _, o, _ in d.own)))


def torques(res, out, kinds=PNG):
    """|force| of every actuator the physics run drives over time (log scale),
    what a clamped step asked, and the drive's declared limit (dashed)."""
    s, scene, tr = res.scenario, res.scene, res.trajectories["physics"]
    rows = drive_demands(scene, tr)
    fig, axes = plt.subplots(len(rows), 1, figsize=(7, 1.7 * len(rows) + 0.6), sharex=True, squeeze=False)
    for ax, e in zip(axes[:, 0], rows):
        name, tau, ask, force = e.name, e.tau, e.ask, e.force
        t, got, asked = _thin(tr.t[:-1], np.abs(tau), np.where(ask != tau, np.abs(ask), np.nan))
        ax.plot(t, got, lw=1, label="the joint got")
        if np.isfinite(asked).any():
            ax.plot(t, asked, lw=0.8, alpha=0.7, label="asked where clamped")
        if force is not None:
            ax.axhline(max(abs(force[0]), abs(force[1])), color="k", ls="--", lw=1,
                       label=f"limit{' (judged, not enforced)' if s.physics.drive.of(name).kind == 'ideal' else ''}")
        ax.set_yscale("log")
        _plain_powers(ax.yaxis)
        ax.set_ylabel(f"|force|, {name}", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t")
    axes[0, 0].set_title(f"{s.name} ({s.variant}): force against limit, {s.physics.drive.kind} drive")
    return _save(fig, out, "torques", kinds)


def write_all(res, out: Path, kinds=PNG) -> list[Path]:
    """Every figure of a run into ``out``, as ``kinds`` (``formats``); returns
    the paths written."""
    scene = res.scene
    every = res.scenario.snapshot_every
    files = []
    for e in res.trajectories:
        files += snapshots(res, scene, e, out, every, kinds)
    files += controls(res, out, kinds)
    files += lyapunov(res, out, kinds)
    files += margins(res, scene, out, kinds)
    if "physics" in res.trajectories or len(res.trajectories) == 1:
        files += path(res, scene, out, kinds)
    if "physics" in res.trajectories and res.trajectories["physics"].physics is not None and _has_limits(res):
        files += torques(res, out, kinds)
    return files


def clearance_variants(results, out: Path, kinds=PNG) -> list[Path]:
    """One scenario's runs (every variant): the least clearance over the judged
    pairs that are not intended contacts, against time, one line per variant
    and engine; below 0 is a collision."""
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colors = plt.cm.tab10(np.arange(len(results)) % 10)
    for res, c in zip(results, colors):
        free = ~res.scene.intended
        for e, tr in res.trajectories.items():
            d = tr.clearance[:, free].min(axis=1) if free.any() else np.full(len(tr.t), np.nan)
            t, d = _thin(tr.t, d)
            ax.plot(t, d, color=c, label=f"{res.scenario.variant}, {e}", **ENGINE_STYLE[e])
            ax.plot(t[-1:], d[-1:], "x" if e == "physics" else "+", color=c, ms=7)   # where the run ended
    ax.axhline(0.0, color="crimson", lw=1.2, label="contact")
    # a run that leaves D(V) within milliseconds must stay visible beside a 40-unit one
    ax.set_xscale("symlog", linthresh=0.01, linscale=0.5)
    _plain_powers(ax.xaxis)
    ax.set_xlim(left=0.0)
    ax.set_xlabel("t, linear below 0.01, logarithmic above  (dashed: kinematic, solid: physics; x, +: end)")
    ax.set_ylabel("least clearance over the pairs")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{results[0].scenario.name}: least clearance, variants side by side")
    return _save(fig, out, "clearance_variants", kinds)


def controller_paths(results, out: Path, name: str = "controllers", kinds=PNG) -> list[Path]:
    """One scenario's runs with several controllers (one variant): every
    controller's end-effector path over the scene, each in its colour
    (dashed: kinematic, solid: physics; x: where the physics run ended)."""
    first = results[0]
    s, scene = first.scenario, first.scene
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    tr0 = next(iter(first.trajectories.values()))
    qpos0 = scene.qpos_of(tr0.q[0])[0]
    _workspace(ax, scene, qpos0, s)
    allpts = [[s.target]]
    colors = plt.cm.tab10(np.arange(len(results)) % 10)
    for res, c in zip(results, colors):
        kind = res.scenario.controller.kind
        for e, tr in res.trajectories.items():
            ee = _ee(res.scenario, _thin(tr.t, tr.q)[1])
            ax.plot(ee[:, 0], ee[:, 1], color=c, label=f"{kind}, {e}", **ENGINE_STYLE[e])
            if e == "physics":
                ax.plot(ee[-1, 0], ee[-1, 1], "x", color=c, ms=7)
            allpts.append(ee)
    ax.plot(*_ee(s, tr0.q[:1])[0], "o", color="k", ms=4, label="start")
    _limits(ax, np.vstack(allpts + [_static_extent(scene, qpos0)]))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    ax.set_title(f"{s.name} ({s.variant}): the end-effector's path, controller by controller")
    return _save(fig, out, name, kinds)
