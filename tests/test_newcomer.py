"""A newcomer's first commands (issue 16): quiet output, a fast --help without Warp, parameters
listed with their units and enforced ranges, the compile notice, parent folders created."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time

import pytest

import warpmps
from warpmps import runtime
from warpmps.config import DT_MIN, SOUND_COURANT_BOUND
from warpmps.params import attribute_docs, parameters

HEAVY = ("warp", "h5py", "pxr", "matplotlib")


def _python(code, cwd=None, env=None):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, timeout=600, env=env)


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["cases"], ["cases", "bridge_small"]], ids=" ".join)
def test_help_and_cases_import_no_warp(argv, tmp_path):
    """`warpmps --help` and `warpmps cases [CASE]` must not import Warp, h5py, usd-core or
    matplotlib (their import is what made --help take seconds); checked through sys.modules."""
    code = ("import sys\nfrom warpmps.cli import main\n"
            f"try:\n    rc = main({argv!r})\nexcept SystemExit as e:\n    rc = e.code\n"
            f"heavy = sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))\n"
            "print('HEAVY', ','.join(heavy), 'RC', rc)\n")
    r = _python(code, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    assert last == "HEAVY  RC 0", last


def test_quiet_run_prints_only_the_closing_line(tmp_path):
    out = tmp_path / "deep" / "out"  # missing parents are created
    r = subprocess.run([sys.executable, "-m", "warpmps", "run", "--quiet", "--duration", "0.01", "--out", str(out)],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    stem = out / warpmps.scenes.DEFAULT_CASE
    for suffix in (".h5", ".usdc", ".usd_frames"):  # the closing line names every file written
        assert f"{stem}{suffix}" in lines[0] and os.path.exists(f"{stem}{suffix}")
    assert lines[0].startswith("warpmps: ") and " steps in " in lines[0]


def test_verbose_shows_warps_own_output(tmp_path):
    r = subprocess.run([sys.executable, "-m", "warpmps", "--verbose", "run", "--quiet", "--duration", "0.005", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "Warp " in r.stdout + r.stderr and "initialized" in r.stdout + r.stderr  # Warp's banner


def test_progress_shows_the_limit_step_not_the_shortened_one(capsys):
    """The progress line prints the step size the run is making (dt[1]), not the last step
    shortened to land on an output time (dt[0])."""
    sim = warpmps.Simulation("dam_break_small", device="cpu")
    sim.run(0.0101, progress=True)  # the last step lands on 0.0101 s, shortened
    err = capsys.readouterr().err
    assert sim.dt < sim.dt_limit  # the last step was shortened
    shown = float(err.rsplit("dt = ", 1)[1].split()[0])
    assert shown == pytest.approx(sim.dt_limit, rel=5e-3)  # printed with 3 digits
    assert "s left" in err  # the ETA


def test_compile_notice_says_what_and_how_long(monkeypatch, capsys):
    """On a cold cache (here: a load that takes 0.8 s), one line says the kernels are compiling
    and one how long it took; on a warm cache (milliseconds) nothing is printed. Only the modules
    of the scene's step are loaded: a dam break loads no rigid-body kernels. The pair passes'
    own Warp modules (kernels/pair_loop.py makes each with module="unique") are in the same
    parallel load, not compiled one by one at the first step, and a Python module's own Warp
    module without kernels is not loaded at all."""
    wp = runtime.init()
    real = wp.force_load
    asked = []

    empty = []

    def slow(*a, **k):
        asked.extend(m.name for m in k["modules"])
        empty.extend(m.name for m in k["modules"] if not m.kernels)  # Warp would compile these for nothing
        time.sleep(0.8)
        return real(*a, **k)

    sim = warpmps.Simulation("dam_break_small", device="cpu")
    monkeypatch.setattr(runtime, "_loaded", set())
    monkeypatch.setattr(runtime, "_notices", True)
    monkeypatch.setattr(wp, "force_load", slow)
    elapsed = sim.solver.load_modules()
    err = capsys.readouterr().err
    assert f"compiling {len(set(asked))} Warp kernel modules for cpu" in err and not empty, empty
    assert f"compiled the kernels in {elapsed:.1f} s" in err and elapsed >= 0.8
    assert "warpmps.kernels.pressure" in asked and "warpmps.kernels.rigid" not in asked and "warpmps.kernels.friction" not in asked
    for term in ("number_density", "pressure_gradient", "viscosity", "collision"):  # the pair passes' unique modules
        assert any(name.startswith(term + "_") for name in asked), f"{term}'s kernel module is not loaded with the others"
    assert not any(name.startswith(("contact_", "friction_")) for name in asked)
    monkeypatch.setattr(wp, "force_load", real)
    monkeypatch.setattr(runtime, "_loaded", set())
    sim.solver.load_modules()  # warm
    assert capsys.readouterr().err == ""


def test_every_parameter_of_every_case_is_documented():
    for name in warpmps.case_names():
        rows = parameters(name)
        assert rows, name
        for r in rows:
            assert r.summary, f"{name}: {r.group} parameter {r.name} has no docstring entry"
        groups = {r.group for r in rows}
        assert groups == {"scene", "run", "solver"}
        sc = warpmps.scenes.CASES[name]
        assert {f.name for f in dataclasses.fields(sc.Params)} <= set(attribute_docs(sc.Params))


def test_parameter_ranges_are_the_enforced_ones():
    """The allowed range listed is recorded from the validation itself, at the case's values:
    dam_break's d0 is bounded by column_width / 4."""
    rows = {r.name: r for r in parameters("dam_break")}
    assert rows["d0"].allowed == "[1e-12, 0.025]" and rows["d0"].unit == "m" and rows["d0"].default == 0.005
    assert rows["beta"].allowed == "(0, 1)"
    assert rows["pressure_gradient"].allowed == "'symmetric', 'standard', 'conservative'"
    assert rows["duration"].default == pytest.approx(0.24) and rows["duration"].unit == "s"
    assert rows["sound_speed"].case_default  # the case chooses 10x its flow speed
    small = {r.name: r for r in parameters("dam_break_small")}
    assert small["d0"].default == 0.01 and small["d0"].case_default
    # a parameter checked three times (LogParams: d0 > 0; the bridge: d0 <= depth * scale / 3; make_case: d0 >= 1e-12) shows the intersection
    bridge = {r.name: r for r in parameters("bridge_small")}
    assert bridge["d0"].allowed == "[1e-12, 0.2]"  # 1.5 m x 0.4 / 3; above a picometre (make_case)
    # the listing and the validation agree: the upper end of d0 is accepted, just above is refused
    warpmps.make_case("dam_break", d0=0.025)
    with pytest.raises(warpmps.ConfigError, match="d0"):
        warpmps.make_case("dam_break", d0=0.0251)


def test_cases_case_prints_the_table(tmp_path):
    r = subprocess.run([sys.executable, "-m", "warpmps", "cases", "friction_slide"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "Scene parameters:" in r.stdout and "Solver settings" in r.stdout and "Run settings:" in r.stdout
    line = next(l for l in r.stdout.splitlines() if l.strip().startswith("angle "))
    assert "deg" in line.split()
    bad = subprocess.run([sys.executable, "-m", "warpmps", "cases", "no_such"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "no_such" in bad.stderr


def test_writers_create_parent_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sim = warpmps.Simulation("dam_break_small", device="cpu")
    sim.step(2)
    sim.write("a/b/run.h5")
    assert (tmp_path / "a" / "b" / "run.h5").exists()
    from warpmps.io.frames import FrameWriter

    w = FrameWriter(tmp_path / "c" / "d" / "run.frames.h5")
    w.write(sim)
    w.close()
    assert (tmp_path / "c" / "d" / "run.frames.h5").exists()


def test_optional_parameter_ranges_are_listed_at_a_none_default():
    """A parameter whose default is None still shows the range its validation enforces on a
    value (recorded by check_optional_range), and the listing agrees with the validation."""
    rows = {r.name: r for r in parameters("hydrostatic")}
    assert rows["probe_radius"].default is None
    assert rows["probe_radius"].allowed == "None or [0.02, 0.2]"  # [d0, depth] at the case's d0 = 0.02 m, depth 0.2 m
    assert rows["speed_limit"].allowed == "None or (0, inf)"
    # a fixed dt's bound, SOUND_COURANT_BOUND d0 / c, at the case's d0 and sound speed
    case = warpmps.make_case("hydrostatic")
    assert rows["dt"].allowed == f"None or [{DT_MIN:g}, {SOUND_COURANT_BOUND * case.scene.d0 / case.solver.sound_speed:g}]"
    warpmps.make_case("hydrostatic", probe_radius=0.2)
    with pytest.raises(warpmps.ConfigError, match=r"probe_radius = 0.01 is out of range: allowed \[0.02, 0.2\]"):
        warpmps.make_case("hydrostatic", probe_radius=0.01)
