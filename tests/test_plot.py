"""Pictures of a run's frames (warpmps/plot.py): PNG size and content, the frame picked, the
animation's frame count, and the errors for bad input. On the CPU, from a tiny dam-break run."""

import os
import sys

import h5py
import matplotlib.image as mpimg
import numpy as np
import pytest

from support import CPU_KERNELS, NO_CPU_REASON
from warpmps.io.frames import FrameWriter, read_frames
from warpmps.model import KIND_NAMES
from warpmps.plot import COLORS, animate, plot_frame

pytestmark = pytest.mark.skipif(not CPU_KERNELS, reason=NO_CPU_REASON)

SMALL = (600, 300)  # pixels: enough for the checks, quick to draw

# A pixel "differs from the white background" when one channel is darker than white by more than
# this: the light-grey walls (0.8) and every colour of the water pass, antialiasing fringes of
# white do not.
NOT_WHITE = 0.1
# A pixel is "coloured" (the water, or a log) when its channels spread by more than this: the grey
# walls, black text and white background have no spread.
COLOURED = 0.15
# Each panel's interior is mostly walls: the side view looks at the tank's back wall, the top view
# at its floor, both wider than the panel's data area less its padding (about 80 % of the pixels
# measured). More than 30 % rules out an empty panel (0 %) or particles drawn as specks.
MIN_NOT_WHITE = 0.30
# The water column (0.1 m x 0.2 m in the side view, 0.1 m x 0.1 m in the top view, of panels about
# 0.47 m x 0.27 m and 0.47 m x 0.17 m) covers 12-15 % of each panel measured. More than 5 % shows
# the water is drawn, over the walls, in each panel.
MIN_WATER = 0.05


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """A tiny dam-break run's frames file (frames at 0, 0.02 and 0.04 s)."""
    from warpmps.cli import main

    out = tmp_path_factory.mktemp("plot_run")
    rc = main(["run", "dam_break", "--d0", "0.025", "--duration", "0.04", "--frames", "--out", str(out), "--quiet", "--no-usd",
               "--device", "cpu"])
    assert rc == 0
    path = out / "dam_break.frames.h5"
    assert path.is_file()
    return str(path)


def panel_pixels(pic):
    """{panel: its interior's RGB pixels}: inside the axes' frame, 3 px in (no spine, no tick)."""
    img = mpimg.imread(pic.path)[..., :3]
    return {view: img[top + 3:bottom - 3, left + 3:right - 3] for view, (left, top, right, bottom) in pic.panels.items()}


def fraction_not_white(a):
    return float(np.mean((1.0 - a.min(axis=-1)) > NOT_WHITE))


def fraction_coloured(a):
    return float(np.mean((a.max(axis=-1) - a.min(axis=-1)) > COLOURED))


def test_png_has_the_size_asked_and_particles_in_each_panel(frames, tmp_path):
    size = (801, 403)  # odd sizes: no rounding to whole inches or even pixels
    pic = plot_frame(frames, out=tmp_path / "f.png", size=size, dpi=96)
    assert pic.path == str(tmp_path / "f.png")
    img = mpimg.imread(pic.path)
    assert img.shape[:2] == (size[1], size[0])  # rows = height, columns = width
    assert set(pic.panels) == {"side", "top"}
    side, top = pic.panels["side"], pic.panels["top"]
    assert side[2] <= top[0]  # side by side: the side view left of the top view
    for view, a in panel_pixels(pic).items():
        assert a.size > 0, view
        assert fraction_not_white(a) > MIN_NOT_WHITE, view
        assert fraction_coloured(a) > MIN_WATER, view


@pytest.mark.parametrize("color", COLORS)
def test_each_color_draws_the_water(frames, tmp_path, color):
    pic = plot_frame(frames, time=0.02, out=tmp_path / f"{color}.png", color=color, size=SMALL)
    assert mpimg.imread(pic.path).shape[:2] == (SMALL[1], SMALL[0])
    for view, a in panel_pixels(pic).items():
        assert fraction_not_white(a) > MIN_NOT_WHITE, (color, view)
        assert fraction_coloured(a) > MIN_WATER, (color, view)
    if color == "none":  # one blue: most water pixels are that colour
        for view, a in panel_pixels(pic).items():
            blue = np.all(np.abs(a - np.array([0x1F, 0x77, 0xB4]) / 255.0) < 0.03, axis=-1)
            assert np.mean(blue) > 0.5 * MIN_WATER, view


def test_the_frame_nearest_the_time_asked(frames, tmp_path):
    times = [t for t, *_ in read_frames(frames)]
    assert times == pytest.approx([0.0, 0.02, 0.04])
    pic = plot_frame(frames, time=0.02, size=SMALL)
    assert pic.time == pytest.approx(0.02)
    assert pic.path == os.path.join(os.path.dirname(frames), "dam_break_t0.020.png")  # the default name: CASE_t{time}.png
    assert os.path.isfile(pic.path)
    assert plot_frame(frames, out=tmp_path / "a.png", size=SMALL).time == pytest.approx(0.04)  # None: the last
    assert plot_frame(frames, time=0.029, out=tmp_path / "b.png", size=SMALL).time == pytest.approx(0.02)
    assert plot_frame(frames, time=0.031, out=tmp_path / "c.png", size=SMALL).time == pytest.approx(0.04)
    assert plot_frame(frames, time=0, out=tmp_path / "d.png", size=SMALL).time == 0.0


def test_logs_are_drawn_in_brown_on_top(tmp_path):
    """A hand-made frame: a wall, water over it, and a log over the water (same x, z and x, y)."""
    path = tmp_path / "logs.frames.h5"
    g = np.arange(0.0, 0.2, 0.01)
    wall = np.array([(x, y, -0.01) for x in g for y in g[:10]] + [(x, 0.11, z) for x in g for z in g[:10]])
    water = np.array([(x, y, z) for x in g[:10] for y in g[:10] for z in g[:10]])
    log = np.array([(x, 0.05, 0.05) for x in g[2:8]] + [(x, 0.04, 0.05) for x in g[2:8]])
    pos = np.concatenate([wall, water, log]).astype(np.float32)
    kind = np.concatenate([np.full(len(wall), KIND_NAMES["wall"]), np.full(len(water), KIND_NAMES["fluid"]),
                           np.full(len(log), KIND_NAMES["rigid"])]).astype(np.int8)
    n = len(pos)
    rows = {"position": pos, "velocity": np.zeros((n, 3), np.float32), "id": np.arange(n, dtype=np.int32),
            "diameter": np.full(n, 0.01, np.float32), "kind": kind, "pressure": np.zeros(n, np.float32)}
    w = FrameWriter(path)
    w.write_snapshot((0.0, rows, None, None, 0))
    w.close()
    pic = plot_frame(path, color="none", size=SMALL)
    brown = np.array([0x8B, 0x5A, 0x2B]) / 255.0
    for view, a in panel_pixels(pic).items():
        # the log: 6 x 2 particles of 0.01 m in panels about 0.2 m across: about 0.3 % of a panel;
        # drawn under the water it would not show at all (the water covers it in both views)
        assert np.mean(np.all(np.abs(a - brown) < 0.03, axis=-1)) > 0.001, view


def test_animate_writes_every_frame(frames, tmp_path):
    PIL_Image = pytest.importorskip("PIL.Image", reason="Pillow is not installed: the GIF's frames cannot be counted")
    n = sum(1 for _ in read_frames(frames))
    path = animate(frames, out=tmp_path / "run.gif", size=SMALL)
    assert path == str(tmp_path / "run.gif")
    with PIL_Image.open(path) as im:
        assert im.n_frames == n == 3
        assert im.size == SMALL
    default = animate(frames, color="none", size=(300, 150), fps=10)
    assert default == os.path.join(os.path.dirname(frames), "dam_break.gif")
    with PIL_Image.open(default) as im:
        assert im.n_frames == n
        assert im.info["duration"] == 100  # ms a frame at fps = 10


def test_animate_names_what_to_install(frames, tmp_path, monkeypatch):
    from matplotlib.animation import FFMpegWriter

    monkeypatch.setattr(FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    with pytest.raises(RuntimeError, match="ffmpeg"):
        animate(frames, out=tmp_path / "run.mp4", size=SMALL)
    monkeypatch.setitem(sys.modules, "PIL", None)  # as if Pillow were not installed
    with pytest.raises(RuntimeError, match="Pillow"):
        animate(frames, out=tmp_path / "run.gif", size=SMALL)
    assert not os.path.exists(tmp_path / "run.mp4") and not os.path.exists(tmp_path / "run.gif")


def empty_frames_file(path):
    """A frames file as the writer lays it out, holding no frame."""
    with h5py.File(path, "w", libver="latest") as f:
        g = f.create_group("frames")
        g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8")
        g.create_dataset("offset", data=np.zeros(1, np.int64), maxshape=(None,))
        for name, shape, dtype in (("position", (0, 3), "f4"), ("velocity", (0, 3), "f4"), ("id", (0,), "i4"), ("diameter", (0,), "f4"),
                                   ("kind", (0,), "i1"), ("pressure", (0,), "f4")):
            g.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:], dtype=dtype)
    return str(path)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(color="velocity"), ["color", "'velocity'", "'speed'", "'pressure'", "'none'"]),
        (dict(color=None), ["color", "'speed'"]),
        (dict(time=1.0), ["time", "range", "0 to 0.04 s"]),
        (dict(time=-0.01), ["time", "range", "0 to 0.04 s"]),
        (dict(time=float("nan")), ["time", "0 to 0.04 s"]),
        (dict(size=(0, 600)), ["size", "in 1..16384"]),
        (dict(size=(1200, -1)), ["size", "in 1..16384"]),
        (dict(size=(70000, 100)), ["size", "in 1..16384"]),  # Pillow's OverflowError after every frame was drawn
        (dict(size=(1200,)), ["size", "(width, height)"]),
        (dict(size=(12.5, 600)), ["size", "whole numbers"]),
        (dict(dpi=0), ["dpi", "[10, 10000]"]),
        (dict(dpi=1.0), ["dpi", "[10, 10000]"]),  # matplotlib's fonts fail below ~10 dpi
        (dict(dpi=1e30), ["dpi", "[10, 10000]"]),  # its renderer runs out of cells
        (dict(out="picture.jpg"), ["out", ".png"]),
    ],
)
def test_plot_frame_bad_input(frames, kwargs, words):
    with pytest.raises(ValueError) as e:
        plot_frame(frames, **kwargs)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(color="speeds"), ["color", "'speed'", "'pressure'", "'none'"]),
        (dict(fps=0), ["fps", "> 0"]),
        (dict(fps=float("inf")), ["fps", "> 0"]),
        (dict(size=(-5, 5)), ["size", "in 1..16384"]),
        (dict(fps=0.001), ["fps = 0.001", "at most 655.35 s", ".mp4"]),  # a GIF frame's 16-bit delay (Pillow's OverflowError)
        (dict(out="run.avi"), ["out", ".gif", ".mp4"]),
    ],
)
def test_animate_bad_input(frames, kwargs, words):
    with pytest.raises(ValueError) as e:
        animate(frames, **kwargs)
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_bad_frames_files(frames, tmp_path):
    for fn in (plot_frame, animate):
        with pytest.raises(ValueError, match="frames_path.*no such file"):
            fn(tmp_path / "missing.frames.h5")
        with pytest.raises(ValueError, match="frames_path.*holds no frame"):
            fn(empty_frames_file(tmp_path / "empty.frames.h5"))
        with pytest.raises(ValueError, match=r"frames_path.*not a frames file.*dam_break\.frames\.h5"):
            fn(frames[: -len(".frames.h5")] + ".h5")  # the run file beside it: the error points at its frames
        (tmp_path / "junk.frames.h5").write_text("not HDF5")
        with pytest.raises(ValueError, match="frames_path.*not readable"):
            fn(tmp_path / "junk.frames.h5")
    assert not any(p.suffix in (".png", ".gif") for p in tmp_path.iterdir())


def test_plot_command(frames, tmp_path, capsys):
    """``warpmps plot RUN.h5 --frame T`` writes the PNG (and ``--animate`` the GIF) from the frames
    beside the run file; bad input ends in one line naming it (exit 2)."""
    from warpmps.cli import main

    run_file = frames.replace(".frames.h5", ".h5")
    out = tmp_path / "look.png"
    assert main(["plot", run_file, "--frame", "0.02", "--out", str(out)]) == 0
    assert mpimg.imread(out).shape[:2] == (600, 1200)  # the default size, (width, height) = (1200, 600)
    capsys.readouterr()
    assert main(["plot", run_file, "--color", "velocity"]) == 2
    assert "color" in capsys.readouterr().err
    assert main(["plot", run_file, "--frame", "0.02", "--animate"]) == 2
    assert "--frame and --animate" in capsys.readouterr().err
    assert main(["plot", frames]) == 2
    assert "is a frames file, not a run file" in capsys.readouterr().err
