"""Pictures of the particles of a run, from its frames file ``CASE.frames.h5``, without a viewer.

    from warpmps.plot import plot_frame, animate
    pic = plot_frame("out/dam_break.frames.h5", time=0.5)   # out/dam_break_t0.500.png
    pic.path, pic.time                                      # the PNG, the time of the frame drawn (s)
    animate("out/dam_break.frames.h5")                      # out/dam_break.gif, every frame

What is drawn: two panels side by side, each with equal aspect and axes in metres: a side view
(x horizontal, z vertical, seen from -y) and a top view (x horizontal, y vertical, seen from
above). Water (kind ``fluid``) is drawn as points coloured by ``color``: ``"speed"`` (|v|, m/s),
``"pressure"`` (Pa), or ``"none"`` (one blue); a colour bar under the panels names the field and
its unit. The colour range is the 0.5-99.5 % percentile range of the water's values (speed from
0), so a few spiking particles do not wash out the rest; values beyond it take the end colours and
the bar shows an arrow at that end. Wall particles (kinds ``wall``, ``small_wall``) are drawn
first, in light grey; rigid bodies (kinds ``rigid``, ``small_rigid``: the logs) last, in brown, on
top. Dummy particles (the layers behind the walls), inflow buffers and removed particles are left
out. Within a layer, the particles nearer the viewer are drawn over those behind. A particle's
marker is as wide as its diameter at the panel's scale, at least ``MIN_MARKER_PX`` pixels. The
figure's title names the case and the frame's time (s).

Rendering is on matplotlib's Agg canvas (no display, no pyplot, the global backend untouched).
A PNG is exactly ``size`` = (width, height) pixels; so is every frame of an animation. An
animation keeps the axis limits and colour range fixed over the whole run. A GIF (Pillow) holds
all its frames in memory until it is written (about 3 x width x height bytes a frame); an MP4
needs the ``ffmpeg`` program.

The frames file is read in HDF5's SWMR mode, like :func:`warpmps.io.frames.read_frames` (so a run
still writing it can be looked at, up to its last whole frame), one frame at a time.
"""

from __future__ import annotations

import importlib
import math
import os
from numbers import Integral, Real
from typing import NamedTuple

import numpy as np

from .model import KIND_NAMES

COLORS = ("speed", "pressure", "none")
"""The allowed values of ``color``."""

MIN_MARKER_PX = 2.0
"""Smallest marker diameter (pixels): particles much smaller than a pixel stay visible."""

_FIELD_LABEL = {"speed": "speed |v| (m/s)", "pressure": "pressure (Pa)"}
_WALL = (KIND_NAMES["wall"], KIND_NAMES["small_wall"])
_FLUID = (KIND_NAMES["fluid"],)
_RIGID = (KIND_NAMES["rigid"], KIND_NAMES["small_rigid"])
_WALL_COLOR = "0.8"  # light grey
_WATER_COLOR = "#1f77b4"  # the blue of color="none"
_RIGID_COLOR = "#8b5a2b"  # brown
_CMAP = "viridis"
_PERCENTILES = (0.5, 99.5)
_VIEWS = (("side", 0, 2, 1, -1), ("top", 0, 1, 2, 1))  # name, horizontal axis, vertical axis, depth axis, depth sign (drawn last: nearest)


class FramePlot(NamedTuple):
    """What :func:`plot_frame` wrote."""

    path: str
    """The PNG written."""
    time: float
    """The time of the frame drawn (s): the frame nearest the time asked for."""
    panels: dict
    """``{"side": box, "top": box}``: where each panel's axes lie in the PNG, box = (left, top,
    right, bottom) in pixels from the image's top-left corner (right and bottom exclusive)."""


# --- checks of the arguments -------------------------------------------------------------------


def _check_color(color):
    if not isinstance(color, str) or color not in COLORS:
        raise ValueError(f"color = {color!r}: allowed {', '.join(repr(c) for c in COLORS)}")
    return color


MAX_PIXELS = 16384  # width or height (px): matplotlib's Agg canvas and a GIF's 16-bit sizes hold it
GIF_MIN_FPS = 100.0 / 65535.0  # a GIF frame's delay is a 16-bit count of centiseconds: at most 655.35 s
DPI_RANGE = (10.0, 1.0e4)  # dots per inch matplotlib draws with (see _check_size)


def _check_size(size, dpi):
    ok = isinstance(size, (tuple, list)) and len(size) == 2 and all(isinstance(v, Integral) and not isinstance(v, bool) for v in size)
    if not ok or min(size) <= 0 or max(size) > MAX_PIXELS:  # Pillow's GIF header holds 16 bits; 1e5 x 1e5 would be tens of GB
        raise ValueError(f"size = {size!r}: allowed (width, height), two whole numbers of pixels in 1..{MAX_PIXELS}")
    # below about 10 dpi matplotlib's fonts fail (FreeType's "invalid ppem"); above 1e4 its renderer
    # runs out of memory or cells (1e5: bad_alloc, 1e30: "Exceeded cell block limit")
    if isinstance(dpi, bool) or not isinstance(dpi, Real) or not (math.isfinite(dpi) and DPI_RANGE[0] <= dpi <= DPI_RANGE[1]):
        raise ValueError(f"dpi = {dpi!r}: allowed a number in [{DPI_RANGE[0]:g}, {DPI_RANGE[1]:g}] (dots per inch)")
    return (int(size[0]), int(size[1])), float(dpi)


def _check_out(out, default, exts, what):
    if out is None:
        return default
    try:
        path = os.fspath(out)
    except TypeError:
        raise ValueError(f"out = {out!r}: allowed a file path ending in {' or '.join(exts)} (None: {os.path.basename(default)})") from None
    if not isinstance(path, str) or os.path.splitext(path)[1].lower() not in exts:
        raise ValueError(f"out = {out!r}: {what}; allowed a file name ending in {' or '.join(exts)} (None: {os.path.basename(default)})")
    return path


def _stem(frames_path):
    """``DIR/CASE`` of ``DIR/CASE.frames.h5`` (of any other name: without its extension)."""
    if frames_path.endswith(".frames.h5"):
        return frames_path[: -len(".frames.h5")]
    return os.path.splitext(frames_path)[0]


# --- reading the frames file --------------------------------------------------------------------


def _open_frames(frames_path):
    """The frames file, open for reading (:class:`warpmps.io.frames.FramesFile`: ``times`` [F]
    (s) of its whole frames, ``frame(k)``), with ``path``; every problem is a ValueError naming
    ``frames_path`` and what is allowed."""
    from .io.frames import FramesFile

    try:
        path = os.fspath(frames_path)
    except TypeError:
        raise ValueError(f"frames_path = {frames_path!r}: allowed the path of a frames file CASE.frames.h5") from None
    if not os.path.isfile(path):
        why = "is a folder" if os.path.isdir(path) else "no such file"
        raise ValueError(f"frames_path = {path!r}: {why}; allowed the frames file CASE.frames.h5 of a run made with --frames")
    try:
        ff = FramesFile(path)
    except KeyError:
        hint = ""
        if os.path.isfile(_stem(path) + ".frames.h5") and not path.endswith(".frames.h5"):
            hint = f" (the frames of this run are in {_stem(path)}.frames.h5)"
        raise ValueError(f"frames_path = {path!r}: not a frames file (no /frames group with the particle datasets){hint}; "
                         "allowed the frames file CASE.frames.h5 that `warpmps run CASE --frames` writes") from None
    except OSError as e:
        raise ValueError(f"frames_path = {path!r}: not readable as an HDF5 frames file ({e})") from None
    if len(ff) == 0:
        ff.close()
        raise ValueError(f"frames_path = {path!r}: holds no frame (allowed a frames file with at least one whole frame)")
    ff.path = path
    return ff


ROWS = ("position", "velocity", "diameter", "kind", "pressure")  # what the pictures read of a frame


def _pick(times, time):
    """Index of the frame nearest ``time`` (None: the last)."""
    if time is None:
        return len(times) - 1
    t0, t1 = float(times[0]), float(times[-1])
    tol = 1e-9 * max(1.0, abs(t0), abs(t1))
    if isinstance(time, bool) or not isinstance(time, Real) or not math.isfinite(time) or not (t0 - tol <= time <= t1 + tol):
        raise ValueError(f"time = {time!r}: outside the frames' range; allowed {t0:.6g} to {t1:.6g} s "
                         f"({len(times)} frame{'' if len(times) == 1 else 's'}; None: the last)")
    return int(np.argmin(np.abs(times - float(time))))


def _field(rows, color):
    if color == "speed":
        return np.linalg.norm(np.asarray(rows["velocity"], np.float64), axis=1)
    return np.asarray(rows["pressure"], np.float64)


def _drawn(kind):
    return np.isin(kind, _WALL + _FLUID + _RIGID)


# --- the figure ----------------------------------------------------------------------------------


def _limits(lo, hi, pad):
    """Axis limits (x, y, z) around the box lo..hi, padded by ``pad`` (m); a flat side gets some width."""
    lo = np.asarray(lo, np.float64) - pad
    hi = np.asarray(hi, np.float64) + pad
    span = max(float(np.max(hi - lo)), 1e-6)
    flat = (hi - lo) < 1e-3 * span
    lo[flat] -= 0.05 * span
    hi[flat] += 0.05 * span
    return lo, hi


def _box(rows):
    """(lo, hi, largest diameter) of the particles drawn (of all, when none is drawn), or None."""
    pos, kind = np.asarray(rows["position"]), np.asarray(rows["kind"])
    sel = _drawn(kind)
    if not sel.any():
        sel = np.ones(len(kind), bool)
    if not sel.any():
        return None
    d = np.asarray(rows["diameter"])[sel]
    return pos[sel].min(axis=0), pos[sel].max(axis=0), float(d.max()) if len(d) else 0.0


def _range(values_list, color):
    """(vmin, vmax, extend) of the colour scale from the water's values of one or more frames."""
    lo, hi, vmin_all, vmax_all = [], [], [], []
    for v in values_list:
        v = v[np.isfinite(v)]
        if len(v):
            a, b = np.percentile(v, _PERCENTILES)
            lo.append(a), hi.append(b), vmin_all.append(v.min()), vmax_all.append(v.max())
    if not lo:
        return 0.0, 1.0, "neither"
    vmin = 0.0 if color == "speed" else float(min(lo))
    vmax = float(max(hi))
    if not vmax > vmin:
        vmax = vmin + (1.0 if vmin == 0 else abs(vmin) * 1e-3)
    below, above = min(vmin_all) < vmin, max(vmax_all) > vmax
    extend = "both" if below and above else "min" if below else "max" if above else "neither"
    return vmin, vmax, extend


class _Picture:
    """The two panels, their scatter layers, and how to put a frame on them."""

    def __init__(self, size, dpi, color, limits, crange):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.colors import Normalize
        from matplotlib.figure import Figure

        w, h = size
        # a hair over the size: the canvas truncates width/dpi * dpi to whole pixels
        self.fig = Figure(figsize=((w + 1e-3) / dpi, (h + 1e-3) / dpi), dpi=dpi, facecolor="white", layout="constrained")
        FigureCanvasAgg(self.fig)
        self.size, self.dpi, self.color = size, dpi, color
        lo, hi = limits
        axes = self.fig.subplots(1, 2)
        self.axes = dict(zip(("side", "top"), axes))
        norm = None
        if color != "none":
            vmin, vmax, extend = crange
            norm = Normalize(vmin=vmin, vmax=vmax)
        self.layers = {}
        names = "xyz"
        for (view, ih, iv, _, _), ax in zip(_VIEWS, axes):
            ax.set_facecolor("white")
            ax.set_xlim(lo[ih], hi[ih])
            ax.set_ylim(lo[iv], hi[iv])
            ax.set_aspect("equal", adjustable="box")
            ax.set_xlabel(f"{names[ih]} (m)")
            ax.set_ylabel(f"{names[iv]} (m)")
            ax.set_title(f"{view} view ({names[ih]}, {names[iv]})", fontsize="medium")
            empty = np.empty((0, 2))
            wall = ax.scatter(empty[:, 0], empty[:, 1], s=1, marker="o", linewidths=0, color=_WALL_COLOR, zorder=1)
            if norm is None:
                water = ax.scatter(empty[:, 0], empty[:, 1], s=1, marker="o", linewidths=0, color=_WATER_COLOR, zorder=2)
            else:
                water = ax.scatter(empty[:, 0], empty[:, 1], c=np.empty(0), s=1, marker="o", linewidths=0, cmap=_CMAP, norm=norm, zorder=2)
            rigid = ax.scatter(empty[:, 0], empty[:, 1], s=1, marker="o", linewidths=0, color=_RIGID_COLOR, zorder=3)
            self.layers[view] = (wall, water, rigid)
        if norm is not None:
            self.fig.colorbar(self.layers["side"][1], ax=list(axes), location="bottom", shrink=0.6, aspect=40, extend=extend,
                              label=_FIELD_LABEL[color])
        self.title = self.fig.suptitle(" ")
        # lay the figure out once, then keep it: the panels do not move between frames
        self.fig.canvas.draw()
        self.fig.set_layout_engine("none")
        self.px_per_m = {}
        for (view, ih, iv, _, _), ax in zip(_VIEWS, axes):
            bb = ax.get_window_extent()
            self.px_per_m[view] = min(bb.width / (hi[ih] - lo[ih]), bb.height / (hi[iv] - lo[iv]))

    def show(self, rows, title):
        pos = np.asarray(rows["position"], np.float64).reshape(-1, 3)
        kind = np.asarray(rows["kind"])
        diam = np.asarray(rows["diameter"], np.float64)
        value = None if self.color == "none" else _field(rows, self.color)
        for view, ih, iv, idepth, sign in _VIEWS:
            to_pt = self.px_per_m[view] * 72.0 / self.dpi
            for layer, kinds in zip(self.layers[view], (_WALL, _FLUID, _RIGID)):
                idx = np.flatnonzero(np.isin(kind, kinds))
                idx = idx[np.argsort(sign * pos[idx, idepth], kind="stable")]  # the nearest last, on top
                layer.set_offsets(pos[idx][:, (ih, iv)])
                d_pt = np.maximum(diam[idx] * to_pt, MIN_MARKER_PX * 72.0 / self.dpi)
                layer.set_sizes(d_pt**2)
                if value is not None and kinds is _FLUID:
                    layer.set_array(value[idx])
        self.title.set_text(title)

    def panels(self):
        """Pixel boxes (left, top, right, bottom) of the two panels, from the image's top-left."""
        h = self.size[1]
        out = {}
        for view, ax in self.axes.items():
            bb = ax.get_window_extent()
            out[view] = (max(0, int(math.floor(bb.x0))), max(0, int(h - math.ceil(bb.y1))),
                         min(self.size[0], int(math.ceil(bb.x1))), min(h, int(h - math.floor(bb.y0))))
        return out

    def close(self):
        self.fig.clear()


def _title(frames_path, t):
    return f"{os.path.basename(_stem(frames_path))}   t = {t:.3f} s"


# --- the two entry points ------------------------------------------------------------------------


def plot_frame(frames_path, time=None, out=None, color="speed", size=(1200, 600), dpi=100) -> FramePlot:
    """Draw the frame nearest ``time`` (s; None: the last) of the frames file ``frames_path`` as a
    PNG of exactly ``size`` = (width, height) pixels at ``dpi``, written to ``out`` (None:
    ``CASE_t{time:.3f}.png`` beside the frames file, the frame's time). ``color``: "speed" (m/s),
    "pressure" (Pa) or "none". Returns a :class:`FramePlot` (path, the frame's time in s, the
    panels' pixel boxes). A ValueError names the bad argument and what is allowed."""
    color = _check_color(color)
    size, dpi = _check_size(size, dpi)
    with _open_frames(frames_path) as fr:
        k = _pick(fr.times, time)
        t = float(fr.times[k])
        path = _check_out(out, f"{_stem(fr.path)}_t{t:.3f}.png", (".png",), "a PNG is written")
        rows = fr.frame(k, ROWS)[1]
    box = _box(rows)
    if box is None:
        lo, hi = np.zeros(3), np.ones(3)
    else:
        lo, hi = _limits(box[0], box[1], 0.5 * box[2] + 0.02 * float(np.max(box[1] - box[0])))
    crange = None
    if color != "none":
        fluid = np.isin(rows["kind"], _FLUID)
        crange = _range([_field(rows, color)[fluid]], color)
    pic = _Picture(size, dpi, color, (lo, hi), crange)
    try:
        pic.show(rows, _title(fr.path, t))
        from .io import ensure_parent

        pic.fig.canvas.print_png(ensure_parent(path))
        return FramePlot(path, t, pic.panels())
    finally:
        pic.close()


def animate(frames_path, out=None, color="speed", fps=None, size=(1200, 600), dpi=100) -> str:
    """Every frame of the frames file ``frames_path`` into an animation ``out`` (None: ``CASE.gif``
    beside the frames file): a GIF (``.gif``, Pillow) or an MP4 (``.mp4``, needs the ``ffmpeg``
    program), by its extension, each frame exactly ``size`` = (width, height) pixels at ``dpi``.
    ``color`` as for :func:`plot_frame`; ``fps``: frames per second (None: from the frame times, so
    the animation plays in model time). Axis limits and the colour range are fixed over the whole
    run. Returns the path written. A ValueError names the bad argument and what is allowed; a
    RuntimeError names what to install when Pillow or ffmpeg is missing."""
    color = _check_color(color)
    size, dpi = _check_size(size, dpi)
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, Real) or not (math.isfinite(fps) and fps > 0)):
        raise ValueError(f"fps = {fps!r}: allowed a number > 0 (frames per second; None: from the frame times)")
    with _open_frames(frames_path) as fr:
        path = _check_out(out, _stem(fr.path) + ".gif", (".gif", ".mp4"), "the animation's format is chosen by its extension")
        writer = _writer(path)
        times = fr.times
        if fps is None:
            steps = np.diff(times)
            steps = steps[steps > 0]
            fps = 1.0 / float(np.median(steps)) if len(steps) else 1.0
            if path.lower().endswith(".gif"):
                fps = max(fps, GIF_MIN_FPS)  # frames far apart in time: each shown as long as a GIF can
        elif path.lower().endswith(".gif") and fps < GIF_MIN_FPS:  # Pillow failed after drawing every frame
            raise ValueError(f"fps = {fps!r}: a GIF frame lasts at most 655.35 s (a 16-bit count of 1/100 s): allowed fps >= "
                             f"{GIF_MIN_FPS:.4g} for a .gif (or write .mp4)")
        # a first pass: the limits and colour range of the whole run
        lo, hi, pad, values = None, None, 0.0, []
        for k in range(len(times)):
            rows = fr.frame(k, ROWS if color == "speed" else ("position", "diameter", "kind", "pressure"))[1]
            box = _box(rows)
            if box is not None:
                lo = box[0] if lo is None else np.minimum(lo, box[0])
                hi = box[1] if hi is None else np.maximum(hi, box[1])
                pad = max(pad, box[2])
            if color != "none":
                values.append(_field(rows, color)[np.isin(rows["kind"], _FLUID)])
        if lo is None:
            lo, hi = np.zeros(3), np.ones(3)
        else:
            lo, hi = _limits(lo, hi, 0.5 * pad + 0.02 * float(np.max(hi - lo)))
        crange = _range(values, color) if color != "none" else None
        del values
        pic = _Picture(size, dpi, color, (lo, hi), crange)
        try:
            from .io import ensure_parent

            w = writer(fps=float(fps))
            with w.saving(pic.fig, ensure_parent(path), dpi):
                for k in range(len(times)):
                    pic.show(fr.frame(k, ROWS)[1], _title(fr.path, float(times[k])))
                    w.grab_frame()
        finally:
            pic.close()
    return path


def _writer(path):
    """The matplotlib writer class for ``path``'s extension, or a RuntimeError naming what to install."""
    if path.lower().endswith(".gif"):
        try:
            importlib.import_module("PIL")  # matplotlib's PillowWriter needs it
        except ImportError:
            raise RuntimeError(f"cannot write {path}: a GIF needs the Python package Pillow (pip install pillow)") from None
        from matplotlib.animation import PillowWriter

        return PillowWriter
    from matplotlib.animation import FFMpegWriter

    if not FFMpegWriter.isAvailable():
        raise RuntimeError(f"cannot write {path}: an MP4 needs the ffmpeg program on the PATH (install ffmpeg, e.g. apt-get install "
                           "ffmpeg or conda install ffmpeg; or matplotlib's rcParams['animation.ffmpeg_path']), or write a .gif")
    return FFMpegWriter
