"""Bad input found by fuzzing the configuration (2026-12-18): each is refused before any work with
an error naming the parameter and what is allowed, where it used to be ignored, blamed on another
parameter, end in a traceback from deep inside, or hang. None of these tests steps a simulation."""

import math
import re

import numpy as np
import pytest

import warpmps
from warpmps import make_case
from warpmps.bodies import LogParams, box_shape, cylinder_shape, line_shape, log_shape, quat_from_axis_angle
from warpmps.cli import main as cli_main
from warpmps.config import DT_MIN, ConfigError, SolverConfig
from warpmps.diagnostics import ChannelLevel, FrontPosition, ProbePressure, SectionDischarge, WaterLevel
from warpmps.emitters import Inflow, Outflow
from warpmps.geometry import Box, Channel, HalfSpaceBelow, Transformed, channel_gravity, trapezoid_section
from warpmps.meshes import cylinder_mesh, sphere_mesh
from warpmps.builder import SceneBuilder


# ------------------------------------------------------------------------------ time step

def test_restart_of_a_run_file_that_stored_an_unused_dt(tmp_path):
    """A run file written before dt without dt_mode = 'fixed' was refused stores that dt: the
    restart leaves it out (it was never used), with a warning, instead of refusing the file."""
    import h5py
    import json

    from warpmps.io.checkpoint import case_from_file

    sim = warpmps.Simulation("hydrostatic", device="cpu", d0=0.05, length=0.2, width=0.2)
    path = tmp_path / "old.h5"
    sim.write(str(path), checkpoint=True)
    with h5py.File(path, "r+") as f:  # as the older code wrote it
        cfg = json.loads(f.attrs["config"])
        assert cfg["solver"]["dt_mode"] == "adaptive"
        cfg["solver"]["dt"] = 1e-4
        f.attrs["config"] = json.dumps(cfg)
    with h5py.File(path, "r") as f, pytest.warns(UserWarning, match="dt = 0.0001 s with dt_mode = 'adaptive': that dt was never used"):
        case = case_from_file(f)
    assert case.solver.dt is None and case.solver.dt_mode == "adaptive"


def test_dt_without_fixed_mode_is_refused_not_ignored():
    """dt is the fixed step: given with the adaptive mode it used to be dropped without a word."""
    with pytest.raises(ConfigError, match=r"dt = 0.0001 s is used only with dt_mode = 'fixed'.*dt_max"):
        make_case("hydrostatic", dt=1e-4)
    assert make_case("hydrostatic", dt_mode="fixed", dt=1e-4).solver.dt == 1e-4


@pytest.mark.parametrize("kw, words", [
    (dict(dt_max=1e-45), ["dt_max", "allowed [1e-09, inf)"]),
    (dict(dt_mode="fixed", dt=1e-45), ["dt", "allowed [1e-09"]),
    (dict(courant_sound=1e-50), ["sound-speed step", "courant_sound"]),
    (dict(sound_speed=1e30), ["sound-speed step", "sound_speed"]),
    (dict(nu=1e30), ["viscous step", "nu"]),
    (dict(courant=1e-20), ["flow-speed step", "raise courant"]),  # the CFL step at the largest speed the guard lets through
    (dict(courant=1e-8, speed_limit=100.0), ["flow-speed step", "lower speed_limit"]),
])
def test_a_step_that_rounds_to_zero_in_float32_is_refused(kw, words):
    """dt is float32 on the device: below ~1e-45 s it is 0 and the run never ends (it hung, with
    no message); with sound_speed or nu of 1e30 the first step went NaN. DT_MIN = 1e-9 s. The
    limits set by d0 are checked when the solver is built (after the scene's memory checks, so
    that a d0 far too fine gets their message, with a d0 that fits), before any step."""
    assert DT_MIN == 1e-9
    with pytest.raises(ConfigError) as e:
        warpmps.Simulation("hydrostatic", device="cpu", d0=0.05, length=0.2, width=0.2, **kw)
    for w in words:
        assert w in str(e.value), (kw, str(e.value))


# ------------------------------------------------------------------------------ term options

def test_term_options_checked_when_the_config_is_made():
    with pytest.raises(ConfigError, match=r"term_options\['shifting'\] names 'coef': allowed 'coefficient'"):
        SolverConfig(term_options={"shifting": {"coef": 0.1}})
    with pytest.raises(ConfigError, match=r"term_options names 'bogus': allowed the optional terms 'shifting'"):
        make_case("hydrostatic", term_options={"bogus": {}})
    with pytest.raises(ConfigError, match=r"coefficient'\] = 2.0 is out of range"):
        SolverConfig(term_options={"shifting": {"coefficient": 2.0}})
    assert SolverConfig(term_options={"shifting": {"coefficient": 0.01}}).term_options["shifting"]["coefficient"] == 0.01


# ------------------------------------------------------------------------------ the right parameter blamed

@pytest.mark.parametrize("case, kw, words", [
    ("hydrostatic", dict(length=-1.0), ["length = -1.0", "allowed (0, inf)"]),  # was blamed on d0, "(0, -0.25]"
    ("hydrostatic", dict(d0=0.1), ["d0 = 0.1", "min(length, width, depth) / 4"]),
    ("floating_log", dict(d0=0.5), ["trunk_diameter", "at least d0"]),
    ("floating_log", dict(trunk_diameter=1.2), ["depth", "trunk_diameter + 2 d0"]),
    ("log_drop", dict(d0=0.3), ["at least 2 d0"]),
    ("friction_slide", dict(d0=0.4), ["box", "each side at least d0"]),
    ("dam_break", dict(d0=0.03), ["d0 = 0.03", "column_width / 4"]),
    ("bridge_small", dict(trunk_diameter=0.1), ["trunk_diameter = 0.1", "d0 / scale"]),  # failed at build, 4 s in, on 0.04
    ("bridge", dict(d0=0.05, scale=2.0, trunk_diameter=0.02), ["trunk_diameter = 0.02", "allowed [0.025, inf)", "d0 / scale"]),
])
def test_a_bound_set_by_another_parameter_says_which(case, kw, words):
    with pytest.raises(ConfigError) as e:
        make_case(case, **kw)
    for w in words:
        assert w in str(e.value), (case, kw, str(e.value))


def test_bridge_log_sizes_at_scale():
    """At scale 2 a trunk of 0.04 m is a 0.08 m log: accepted with d0 = 0.05 m (the unscaled check
    refused it); a trunk whose scaled size rounds just below d0 (0.01 x 0.7 < 0.007) still builds."""
    from warpmps.scenes.bridge import Params
    from warpmps.scenes.bridge.build import _log

    assert Params(d0=0.05, scale=2.0, trunk_diameter=0.04, log_count=0).trunk_diameter == 0.04
    p = Params(d0=0.007, scale=0.7, trunk_diameter=0.01, trunk_length=0.5, root_length=0.0, log_count=0)
    assert 0.01 * 0.7 < 0.007 and len(_log(p).points) > 0


def test_friction_slide_box_of_two_sides_is_a_config_error():
    with pytest.raises(ConfigError, match=r"box = \(0.6, 0.6\) must be three lengths"):
        make_case("friction_slide", box=(0.6, 0.6))


def test_bridge_without_piers_takes_a_channel_narrower_than_a_pier():
    """A lab flume 0.25 m wide, no pier: the pier's width (0.3 m) no longer refuses it."""
    case = make_case("bridge_small", width=0.25, piers=0, log_count=0)
    assert case.scene.width == 0.25
    with pytest.raises(ConfigError, match="pier_width = 0.3 is out of range.*below width"):
        make_case("bridge_small", width=0.25, piers=1, log_count=0)


def test_huge_lengths_hit_the_memory_check_not_numpy():
    """trunk_length = 1e30 used to hang in log_shape, 1e30 long or wide walls to end in numpy's error."""
    with pytest.raises(ConfigError, match="the wall would not fit at d0 = 0.1 m: .*make length = 1e\\+30 m and width = 1.6 m smaller$"):
        warpmps.Simulation("friction_slide", device="cpu", length=1e30)
    with pytest.raises(ConfigError, match=r"the log's trunk would not fit at d0 = 0.1 m: .*make trunk_length = 1e\+30 m and trunk_diameter = 0.4 m smaller$"):
        log_shape(LogParams(trunk_length=1e30))  # no d0 suggestion: none below the trunk's diameter would fit
    with pytest.raises(ConfigError, match=r"the log's roots would not fit at d0 = 0.1 m: .*make root_length = 1e\+30 m smaller$"):
        log_shape(LogParams(root_length=1e30))
    with pytest.raises(ConfigError, match="the box would not fit"):
        box_shape((1e30, 1.0, 1.0), 0.1, 700.0)
    with pytest.raises(ConfigError, match=r"the log's trunk would not fit at d0 = 1e-05 m: .*smaller, or d0 larger \(about .* m would fit\)"):
        log_shape(LogParams(d0=1e-5))  # here d0 is what is too small: the suggestion stays
    case = make_case("friction_slide", width=1e30)
    with pytest.raises(ConfigError, match="the wall would not fit at d0 = 0.1 m: .*width = 1e\\+30 m smaller"):
        warpmps.Simulation(case, device="cpu")


# ------------------------------------------------------------------------------ study, export, CLI

def test_study_without_gravity_is_refused_before_work():
    from warpmps import study

    with pytest.raises(ConfigError, match=r"gravity = \(0.0, 0.0, 0.0\).*needs gravity"):
        study.error_vs_runtime("dam_break_small", [0.02], device="cpu", gravity=(0.0, 0.0, 0.0))


@pytest.mark.parametrize("args, words", [
    (["--usd-color-range", "1,0"], ["--usd-color-range", "LO < HI"]),
    (["--usd-color-range", "abc"], ["--usd-color-range", "LO,HI"]),
    (["--usd-kinds", ","], ["--usd-kinds", "names no particle kind"]),
    (["--out", "x.txt"], ["--out", ".usdc"]),
])
def test_export_usd_bad_options_are_one_line_before_reading(tmp_path, capsys, args, words):
    """Checked before the run file is read: the run file here is not even a warpmps file."""
    run = tmp_path / "r.h5"
    run.write_bytes(b"not hdf5")
    rc = cli_main(["export-usd", str(run), *args])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("warpmps: error:") and err.count("\n") == 1, err
    for w in words:
        assert w in err, err


def test_export_vtkhdf_refuses_a_bad_slope(tmp_path):
    from warpmps.io.vtkhdf import export_vtkhdf, write_vtkhdf

    for bad in (math.nan, True, "0.1", 2.0):
        with pytest.raises(ValueError, match=r"slope_angle = .*allowed a number in \[-pi/2, pi/2\]"):
            export_vtkhdf(tmp_path / "none.frames.h5", tmp_path / "x.vtkhdf", slope_angle=bad)
        with pytest.raises(ValueError, match="slope_angle"):
            write_vtkhdf([], tmp_path / "x.vtkhdf", slope_angle=bad)


def test_sweep_duration_below_what_a_run_takes_is_refused(tmp_path):
    from warpmps.ensemble import Sweep, plan

    with pytest.raises(ConfigError, match=r"duration = 1e-12 .*allowed \[1e-09, inf\)"):
        Sweep("bridge_small", plan("bridge_small", seeds=1), duration=1e-12, out_dir=str(tmp_path / "s"))


# ------------------------------------------------------------------------------ scene-author helpers

@pytest.mark.parametrize("make, words", [
    (lambda: WaterLevel("l", [(0, 0, 0)], 0.0, 1.0), ["half_width = 0.0"]),  # was an all-NaN series
    (lambda: WaterLevel("l", [(0, 0, 0)], -0.1, 1.0), ["half_width = -0.1"]),  # was a level of 0
    (lambda: WaterLevel("l", [(0, math.nan, 0)], 0.1, 1.0), ["bed_points"]),
    (lambda: ProbePressure([(0, 0, 0), (1, 0, 0)], [0.1]), ["depths", "2 points"]),
    (lambda: ProbePressure([(0, 0, math.nan)], [0.1]), ["points"]),
    (lambda: FrontPosition((0, 0, 0), (0, 0, 0), 0.1), ["direction", "not all 0"]),
    (lambda: FrontPosition((0, 0, 0), (1, 0, 0), math.nan), ["band"]),
    (lambda: ChannelLevel("l", 1.0, 0.2, 0.0, 1.0, 0.0), ["ChannelLevel d = 0.0"]),  # was a ZeroDivisionError
    (lambda: ChannelLevel("l", 1.0, 0.2, 1.0, 0.5, 0.1), ["y1 = 0.5", "above y0"]),
    (lambda: SectionDischarge(1.0, math.nan, 0.0, 1.0), ["length"]),
    (lambda: Outflow(math.nan, 0.0), ["Outflow x_out"]),
    (lambda: HalfSpaceBelow(math.nan), ["level"]),
    (lambda: HalfSpaceBelow(1.0, lo=(0, 0, 0), hi=(1, -1, 1)), ["hi > lo"]),
    (lambda: trapezoid_section(1.0, 0.5, math.nan), ["side_slope"]),
    (lambda: channel_gravity(math.nan), ["slope"]),
    (lambda: quat_from_axis_angle((0, 0, 0), 1.0), ["axis"]),  # was a NaN quaternion
    (lambda: box_shape((1, 1, 1), 0.0, 700.0), ["d = 0.0"]),  # was a ZeroDivisionError
    (lambda: WaterLevel("", [(0, 0, 0)], 0.1, 1.0), ["WaterLevel name = ''"]),  # a series without a name
    (lambda: ChannelLevel(None, 1.0, 0.2, 0.0, 1.0, 0.1), ["ChannelLevel name = None"]),
    (lambda: Inflow(0.0, 0.4, 1.0), ["Inflow velocity = 1.0", "ux > 0"]),  # was "'float' object is not iterable"
    (lambda: Inflow(0.0, 0.0, (1.0, 0.0, 0.0)), ["Inflow buffer_length = 0.0"]),
    (lambda: Inflow(math.nan, 0.4, (1.0, 0.0, 0.0)), ["Inflow release_x = nan"]),
    (lambda: Transformed(Box((0, 0, 0), (1, 1, 1)), rotation=(math.nan, 0, 0, 1)), ["rotation"]),
    (lambda: Transformed(Box((0, 0, 0), (1, 1, 1)), scale="2"), ["scale = '2'"]),
    (lambda: Channel(trapezoid_section(1.0, 0.5, 1.0), 2.0, overbank=math.nan), ["overbank = nan"]),
    (lambda: sphere_mesh((0, 0, 0), 1.0, subdivisions=2.5), ["subdivisions = 2.5"]),
    (lambda: cylinder_mesh((0, 0, 0), 1.0, 1.0, segments=math.nan), ["segments = nan"]),
    (lambda: cylinder_shape(math.nan, 1.0, 0.1, 700.0), ["radius = nan"]),
    (lambda: line_shape(2.5, 0.1, 700.0), ["count = 2.5"]),
    (lambda: line_shape(3, 0.1, 700.0, direction=(0, 0, 0)), ["direction", "not all 0"]),
])
def test_scene_helpers_refuse_bad_values(make, words):
    with pytest.raises(ValueError) as e:
        make()
    for w in words:
        assert w in str(e.value), str(e.value)


@pytest.mark.parametrize("kw, words", [
    (dict(wall_layers=0), ["wall_layers = 0", "1..8"]),
    (dict(wall_layers=2.5), ["wall_layers = 2.5"]),
    (dict(wall_layers=100), ["wall_layers = 100"]),
    (dict(dummy_layers=-1), ["dummy_layers = -1", "0..8"]),
])
def test_add_tank_checks_its_layers_as_add_solid_does(kw, words):
    b = SceneBuilder(0.05)
    with pytest.raises(ConfigError) as e:
        b.add_tank((0, 0, 0), (0.5, 0.5, 0.5), **kw)
    for w in words:
        assert w in str(e.value)


def test_a_box_with_hi_below_lo_is_refused_not_empty():
    b = SceneBuilder(0.05)
    with pytest.raises(ConfigError, match="add_fluid_block: .*hi > lo"):
        b.add_fluid_block((0, 0, 0.5), (0.5, 0.5, 0.0))
    with pytest.raises(ConfigError, match="add_tank: .*hi > lo"):
        b.add_tank((0, 0, 0), (0.5, np.nan, 0.5))
    b.add_fluid_block((0, 0, 0), (0.2, 0.2, 0.2))  # the right way round: 4 x 4 x 4 particles


def test_run_refuses_outputs_and_callbacks_of_the_wrong_kind():
    sim = warpmps.Simulation("hydrostatic", device="cpu", length=0.2, width=0.2, d0=0.05)
    with pytest.raises(ConfigError, match="on_output = 5 must be a function"):
        sim.run(0.01, on_output=5)
    with pytest.raises(ConfigError, match="outputs = 'x' must be a warpmps.Recorder"):
        sim.run(0.01, outputs="x")
    assert sim.steps == 0  # refused before any step
    with pytest.raises(ConfigError, match="out = None: give the output folder"):
        warpmps.Recorder(out=None)


def test_scene_params_built_directly_check_their_types():
    """make_case checked the types; a Params built by hand (a notebook, a scene file) now does too."""
    from warpmps.scenes import bridge, dam_break, hydrostatic

    with pytest.raises(ConfigError, match=r"slab_layers = 2.5"):
        dam_break.Params(slab_layers=2.5)
    with pytest.raises(ConfigError, match=r"settle_time = '1'"):
        hydrostatic.Params(settle_time="1")
    with pytest.raises(ConfigError, match=r"piers = 1.5"):
        bridge.Params(piers=1.5)
    assert dam_break.Params(slab_layers=np.int64(3)).slab_layers == 3 and type(dam_break.Params(slab_layers=np.int64(3)).slab_layers) is int


@pytest.mark.parametrize("text", ["(0,0,-9.81", "0,0,-9.81)", "((0,0,-9.81))", "(0,0,-9.81]"])
def test_a_vector_with_unbalanced_brackets_is_refused(text):
    # used to parse as (0, 0, -9.81): every bracket was stripped, so a typing slip went unseen
    with pytest.raises(ConfigError, match=r"gravity = .* is not a valid tuple \(numbers separated by commas"):
        make_case("dam_break_small", gravity=text, strings=True)
    for good in ("(0, 0, -9.81)", "[0, 0, -9.81]", "0,0,-9.81"):
        assert make_case("dam_break_small", gravity=good, strings=True).solver.gravity == (0.0, 0.0, -9.81)


def test_remove_fluid_near_refuses_a_distance_or_points_that_remove_nothing_by_accident():
    b = SceneBuilder(0.05)
    b.add_fluid_block((0, 0, 0), (0.2, 0.2, 0.2))
    for d in (math.nan, 0.0, -0.1):  # nan removed nothing, 0 divided by zero
        with pytest.raises(ConfigError, match="distance = "):
            b.remove_fluid_near([(0.1, 0.1, 0.1)], d)
    with pytest.raises(ConfigError, match="points must be finite"):
        b.remove_fluid_near([(0.1, math.nan, 0.1)], 0.06)
    with pytest.raises(ConfigError, match=r"points must be an \[M, 3\] array"):
        b.remove_fluid_near([(0.1, 0.1)], 0.06)
    # the 8 particles around the block's centre (0.1, 0.1, 0.1) lie 0.025 * sqrt(3) = 0.043 m from it
    assert b.remove_fluid_near([(0.1, 0.1, 0.1)], 0.05) == 8


def _scene(params_fields="", **attrs):
    """A user scene: a frozen Params with d0 and ``params_fields``, plus class attributes."""
    import dataclasses

    ns = {}
    exec("from dataclasses import dataclass\n@dataclass(frozen=True)\nclass P:\n    d0: float = 0.05\n" + params_fields, ns)  # noqa: S102
    body = dict(name="mine", Params=ns["P"], build=lambda self, b, p, s: None, reference_speed=lambda self, p, s: 1.0)
    body.update(attrs)
    assert dataclasses.is_dataclass(ns["P"])
    return type("Mine", (warpmps.Scene,), body)()


@pytest.mark.parametrize("fields, attrs, words", [
    # a Params field named like a solver / run setting took the key: --set beta=0.5 set the scene's beta only
    ("    beta: float = 0.97\n", {}, ["Params field 'beta'", "SolverConfig setting"]),
    ("    duration: float = 0.01\n", {}, ["Params field 'duration'", "RunConfig setting"]),
    ("", dict(solver_defaults={"no_such": 1}), ["solver_defaults has 'no_such'", "SolverConfig", "beta"]),  # was a TypeError
    ("", dict(run_defaults=[("duration", 1.0)]), ["run_defaults = [('duration', 1.0)] must be a dict"]),
    ("", dict(name="../escaped"), ["name = '../escaped'", "without a folder"]),  # wrote CASE.h5 outside --out
    ("", dict(name="."), ["name = '.'"]),
    ("", dict(reference_speed=lambda self, p, s: None), ["reference_speed returned None", "m/s > 0"]),  # a TypeError
    ("", dict(reference_speed=lambda self, p, s: "fast"), ["reference_speed returned 'fast'"]),
    ("    depth: float = 0.2\n    def __post_init__(self):\n        if self.depth > 0.3:\n            raise ValueError('too deep')\n",
     dict(), None),  # a user's own ValueError: a ConfigError naming the case (the CLI exits 2)
])
def test_user_scene_definitions_are_checked(fields, attrs, words):
    if words is None:
        with pytest.raises(ConfigError, match="case 'mine': too deep"):
            make_case(_scene(fields, **attrs), depth=0.5)
        assert make_case(_scene(fields, **attrs), depth=0.25).scene.depth == 0.25
        return
    with pytest.raises(ConfigError) as e:
        make_case(_scene(fields, **attrs))
    for w in words:
        assert w in str(e.value), str(e.value)


@pytest.mark.parametrize("text, words", [
    ("import warpmps\nclass S(warpmps.Scene)\n    name = 's'\n", ["SyntaxError at line 2"]),
    ("import warpmps\nimport no_such_module_here\n", ["failed while loading at line 2", "ModuleNotFoundError", "no_such_module_here"]),
    ("x = 1 / 0\n", ["failed while loading at line 1", "ZeroDivisionError"]),
    (b"# \xff\xfe not UTF-8\n", ["is not UTF-8 text"]),
])
def test_a_scene_file_that_does_not_load_is_one_error_line(tmp_path, capsys, text, words):
    path = tmp_path / "scene.py"
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    assert cli_main(["run", str(path), "--device", "cpu", "--quiet", "--out", str(tmp_path / "out")]) == 2  # was a traceback, exit 1
    err = capsys.readouterr().err
    assert err.startswith("warpmps: error: scene file") and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "out").exists()


def test_add_fluid_that_would_add_no_water_is_refused():
    # each used to build without a word and no water (add_solid refuses a solid too thin already)
    box = Box((0.0, 0.0, 0.0), (0.2, 0.2, 0.2))
    cases = [
        (lambda b: b.add_fluid(Box((0.0, 0.0, 0.0), (0.2, 0.2, 1e-4))), "holds no lattice cell centre at d0 = 0.05 m"),
        (lambda b: b.add_fluid(box, below=-5.0), "all of it lies above below = -5 m"),
        (lambda b: (b.add_solid(box), b.add_fluid(box)), "every cell of it is inside a solid or an earlier fluid region"),
    ]
    for add, why in cases:
        b = SceneBuilder(0.05)
        add(b)
        with pytest.raises(ValueError, match=r"add_fluid region \d \(Box, bounds .*\) adds no water: (it )?" + why):
            b.build_solids()
    b = SceneBuilder(0.05)
    b.origin = (math.nan, 0.0, 0.0)
    b.add_fluid(box)
    with pytest.raises(ConfigError, match="origin = "):  # was NaN lattice positions: no water, RuntimeWarnings only
        b.build_solids()
    b = SceneBuilder(0.05)
    for kw, words in ((dict(velocity=(1.0, 2.0)), "velocity = (1.0, 2.0) must be three finite numbers"),
                      (dict(below="x"), "below = 'x' must be a finite number")):
        with pytest.raises(ValueError, match=re.escape(words)):
            b.add_fluid(box, **kw)
    with pytest.raises(ValueError, match="region = 'not a shape' must be a warpmps.geometry shape"):
        b.add_fluid("not a shape")  # was an AttributeError at build_solids
    b.add_fluid(box)
    b.build_solids()
    assert b.count == 64  # the right way: 4 x 4 x 4 cells


def _usd_box(path, meters_per_unit=1.0, up_axis="Z"):
    """A unit box on a USD stage with the given metadata (the layer's text, so any value can be written)."""
    from warpmps.meshes import box_mesh, write_usd_mesh

    write_usd_mesh(path, box_mesh((0, 0, 0), (1, 1, 1)))
    text = path.read_text()
    text = text.replace("metersPerUnit = 1", f"metersPerUnit = {meters_per_unit}").replace('upAxis = "Z"', f'upAxis = "{up_axis}"')
    path.write_text(text)
    return path


def test_mesh_files_and_mesh_helpers_refuse_bad_input(tmp_path):
    from warpmps import meshes
    from warpmps.bodies import mesh_shape
    from warpmps.geometry import MeshSolid

    ok = _usd_box(tmp_path / "ok.usda")
    assert meshes.load_mesh(ok).volume() == pytest.approx(1.0)
    # metersPerUnit = -1 used to mirror the box to [-1, 0]^3 without a word; upAxis X was read as Z
    for mpu in ("-1", "0", "nan", "inf"):
        with pytest.raises(ValueError, match=r"metersPerUnit = .* must be a finite number > 0"):
            meshes.load_mesh(_usd_box(tmp_path / f"mpu_{mpu}.usda", meters_per_unit=mpu))
    with pytest.raises(ValueError, match="upAxis = 'X' is not a USD up axis: allowed 'Y' or 'Z'"):
        meshes.load_mesh(_usd_box(tmp_path / "x_up.usda", up_axis="X"))
    # files that are not what their name says: pxr.Tf.ErrorException (a traceback from the CLI);
    # with trimesh KeyError 'x', reshape errors ("not enough values to unpack")
    bad = tmp_path / "garbage.usda"
    bad.write_text("this is not a mesh\n1 2\n")
    with pytest.raises(ValueError, match=r"cannot read mesh file .*garbage\.usda' as \.usda .*is not a valid usda layer"):
        meshes.load_mesh(bad)
    meshes.write_stl(tmp_path / "b.stl", meshes.box_mesh((0, 0, 0), (1, 1, 1)))
    with pytest.raises(ValueError, match="prim_path = '/M' picks a prim of a USD file"):
        meshes.load_mesh(tmp_path / "b.stl", prim_path="/M")  # was ignored
    with pytest.raises(ValueError, match="path = 123 must be a mesh file's path"):
        meshes.load_mesh(123)
    with pytest.raises(ValueError, match="MeshSolid: mesh = None"):
        MeshSolid(None)
    # vectors of the wrong length: numpy's reshape and broadcast messages named no argument
    for make, words in (
        (lambda: meshes.box_mesh((0, 0), (1, 1)), "mesh 'box': lo = (0, 0) must be three finite numbers"),
        (lambda: meshes.sphere_mesh((0, 0), 1.0), "mesh 'sphere': center = (0, 0)"),
        (lambda: meshes.cylinder_mesh((0, 0), 1.0, 1.0), "mesh 'cylinder': center = (0, 0)"),
        (lambda: meshes.extrusion_mesh([(0, 0), (1, 0), (0, 1)], 1.0, origin=(0, 0)), "mesh 'extrusion': origin = (0, 0)"),
        (lambda: meshes.box_mesh((0, 0, 0), (1, 1, 1)).transformed(translation=(0, 0)), "translation = (0, 0)"),
        (lambda: meshes.box_mesh((0, 0, 0), (1, 1, 1)).transformed(scale=(1, 1)), "scale = (1, 1) must be one number or three"),
        (lambda: meshes.box_mesh((0, 0, 0), (1, 1, 1)).transformed(rotation=(0, 0, 1)), "rotation = (0, 0, 1) must be a quaternion"),
        # resolution: each subdivision is 4x the triangles (12 would be 335 M, several GB)
        (lambda: meshes.sphere_mesh((0, 0, 0), 1.0, subdivisions=12), "subdivisions = 12 is out of range: allowed 0..8"),
        (lambda: meshes.cylinder_mesh((0, 0, 0), 1.0, 1.0, segments=2_000_000), "segments = 2000000 is out of range: allowed 3..100000"),
        (lambda: meshes.write_usd_mesh(tmp_path / "m.usda", meshes.box_mesh((0, 0, 0), (1, 1, 1)), prim_path="Mesh"),
         "prim_path = 'Mesh' must be an absolute USD prim path"),
        (lambda: meshes.write_usd_mesh(tmp_path / "m.usda", "not a mesh"), "mesh = 'not a mesh' must be a warpmps.meshes.TriangleMesh"),
        (lambda: mesh_shape("log.stl", 0.05, 500.0), "mesh = 'log.stl' must be a warpmps.meshes.TriangleMesh"),
    ):
        with pytest.raises(ValueError, match=re.escape(words)):
            make()
    # a body mesh far too large for its d0 (a mesh in mm read as m) meets the memory check, not
    # numpy's "Unable to allocate 59.8 GiB"
    with pytest.raises(ConfigError, match=r"the body mesh 'box' would not fit at d0 = 0.001 m: .*make the mesh \(200 x 200 x 200 m"):
        mesh_shape(meshes.box_mesh((0, 0, 0), (200, 200, 200)), 0.001, 500.0)
    pytest.importorskip("trimesh")
    for ext in (".ply", ".off", ".glb"):
        bad = tmp_path / f"garbage{ext}"
        bad.write_text("this is not a mesh\n1 2\n")
        with pytest.raises(ValueError, match=rf"cannot read mesh file .*garbage\{ext}' as \{ext} \(not such a file, or a damaged one\)"):
            meshes.load_mesh(bad)
    # text that is no mesh, and random bytes (neither binary STL nor UTF-8 text: without the optional
    # charset_normalizer, trimesh raised "No module named 'charset_normalizer'"; now read as Latin-1 and refused by the
    # parser): one error naming the file
    for name, data in (("words.obj", b"hello world\nnot a mesh\n"), ("words.stl", b"solid x\nfacet normal 0 0 1\nendsolid\n"),
                       ("noise.stl", bytes(np.random.default_rng(3).integers(0, 256, 300, dtype=np.uint8)))):
        bad = tmp_path / name
        bad.write_bytes(data)
        with pytest.raises(ValueError, match=rf"cannot read mesh file .*{re.escape(name)}' as \.(obj|stl)"):
            meshes.load_mesh(bad)


def test_a_scheduler_address_where_another_service_answers_is_refused(tmp_path, capsys):
    """Something that is not a Dask scheduler answers (here an HTTP-like reply): Dask's handshake
    read its bytes as a message length and asked for 3 EiB (a MemoryError traceback); now one
    error line, before any member runs."""
    import socket
    import threading

    pytest.importorskip("distributed")
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(5)
    port = srv.getsockname()[1]

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            try:
                c.recv(1024)
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            except OSError:
                pass
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    try:
        rc = cli_main(["sweep", "dam_break_small", "--quiet", "--duration", "0.001", "--out", str(tmp_path / "sweep"),
                       "--scheduler", f"tcp://127.0.0.1:{port}"])
    finally:
        srv.close()
    err = capsys.readouterr().err
    assert rc == 2 and "did not complete Dask's handshake (not a Dask scheduler" in err and "Traceback" not in err, err


def test_series_lookups_and_the_blocking_rule_refuse_what_is_not_there():
    from warpmps.ensemble.sweep import blocking

    sim = warpmps.Simulation("hydrostatic", device="cpu", length=0.2, width=0.2, d0=0.05)
    with pytest.raises(KeyError, match="no series 'nope' in this run: allowed 'time'"):  # was a bare KeyError: 'nope'
        sim.series_array("nope")
    with pytest.raises(KeyError, match="no body series 'nope': allowed 'position'"):
        sim.bodies_array("nope")
    t = [0.0, 0.5, 1.0]
    with pytest.raises(ConfigError, match="hold_time = -1"):  # every held log was "blocked"
        blocking(t, [[True], [True], [True]], hold_time=-1)
    with pytest.raises(ValueError, match=r"held has the shape \(2, 1\): it must be \[T, K\] with T = 3"):
        blocking(t, [[True], [True]])
    assert blocking(t, [True, True, True], hold_time=1.0)["blocked"]  # [T]: one log


def test_writers_refuse_a_suffix_their_viewers_would_not_open(tmp_path):
    from warpmps import meshes
    from warpmps.io.vtkhdf import export_vtkhdf, write_vtkhdf

    with pytest.raises(ValueError, match=r"path = '.*x.txt': an STL file is named .stl"):
        meshes.write_stl(tmp_path / "x.txt", meshes.box_mesh((0, 0, 0), (1, 1, 1)))
    for fn in (lambda out: write_vtkhdf([], out), lambda out: export_vtkhdf(tmp_path / "none.frames.h5", out)):
        with pytest.raises(ValueError, match=r"out_path = '.*x.txt': a VTKHDF file is named .vtkhdf"):
            fn(tmp_path / "x.txt")  # refused before the frames are read
    assert not any(tmp_path.iterdir())


def test_a_key_given_in_overrides_and_as_a_keyword_is_refused():
    with pytest.raises(ConfigError, match=r"d0 is given twice \(d0=0.02 in overrides and d0=0.01 as a keyword\)"):
        make_case("dam_break_small", {"d0": 0.02}, d0=0.01)  # the keyword used to win silently (the CLI refuses --set twice)
    assert make_case("dam_break_small", {"d0": 0.02}, beta=0.9).scene.d0 == 0.02


def test_batch_and_simulation_objects_of_the_wrong_kind_are_refused():
    import dataclasses

    from warpmps.batch import Batch

    sim = warpmps.Simulation("dam_break_small", device="cpu")
    with pytest.raises(ConfigError, match="member 1 = 'x' is not a warpmps.Simulation"):  # was an AttributeError
        Batch([sim, "x"])
    other = warpmps.Simulation("dam_break_small", device="cpu")
    batch = Batch([sim, other])
    for k in (7, -1, 1.0, True):  # 7 was an IndexError; -1 loaded the last member
        with pytest.raises(ConfigError, match=r"k = .* is not a member of this batch: allowed 0..1"):
            batch.load(k)
    with pytest.raises(ConfigError, match="case.scene = None must be the scene's Params"):
        warpmps.Simulation(dataclasses.replace(sim.case, scene=None), device="cpu")  # was an AttributeError
    lone = warpmps.Simulation("dam_break_small", device="cpu")
    lone.on_batch = 5
    with pytest.raises(ConfigError, match="on_batch = 5 must be a function"):  # was a TypeError after the first batch of steps
        lone.run(0.01)
    assert lone.steps == 0


def test_changed_scene_and_case_descriptions_are_checked(tmp_path):
    sim = warpmps.Simulation("dam_break_small", device="cpu")
    path = tmp_path / "run.h5"
    sim.write(path)
    for value, words in (("bogus", "allowed 'stored' or 'file'"), ("stored", "built-in case 'dam_break_small', which stores no scene")):
        with pytest.raises(ConfigError, match=words):  # both used to be accepted and ignored for a built-in case
            warpmps.Simulation.restart(path, device="cpu", changed_scene=value)
    with pytest.raises(ConfigError, match="description = 42 must be text"):
        warpmps.register_case("described_test", _scene(), description=42)


def test_scene_file_errors_point_at_the_file_they_are_in(tmp_path):
    from warpmps.scene import load_scene_file

    (tmp_path / "helper_bad.py").write_text("x = (\n")
    scene = tmp_path / "scene.py"
    scene.write_text(f"import sys\nsys.path.insert(0, {str(tmp_path)!r})\nimport helper_bad\n")
    with pytest.raises(ConfigError, match=r"scene\.py failed while loading: SyntaxError in .*helper_bad\.py, line 1"):
        load_scene_file(scene)  # the error is in the module it imports, not at the scene file's line 1


def test_scene_names_and_defaults_that_are_fine_are_accepted():
    # any file name without a folder or a leading dot (not only ASCII identifiers); None defaults as none
    case = make_case(_scene(name="écoulement-v2.1", solver_defaults=None, run_defaults=None, param_defaults=None))
    assert case.name == "écoulement-v2.1"


def test_sweep_plans_run_and_record_arguments_are_bounded(tmp_path):
    from warpmps import stability
    from warpmps.ensemble.sweep import MAX_MEMBERS, plan
    from warpmps.recorder import MAX_FRAME_STEP, Recorder, frame_step

    with pytest.raises(ConfigError, match=r"seeds = 100000000 is out of range: allowed 1..100,000"):
        plan("bridge_small", seeds=100_000_000)  # used to hang in planning, 4 GB deep
    with pytest.raises(ConfigError, match=r"would have 200,000 members \(100,000 seeds x 2 grid points\)"):
        plan("bridge_small", seeds=MAX_MEMBERS, grid={"deck_clearance": [1.7, 2.1]})
    with pytest.raises(ConfigError, match="seed0 = 5: case 'dam_break_small' has no 'seed' parameter"):
        plan("dam_break_small", seed0=5)  # wrote seed -1 into sweep.csv
    with pytest.raises(ConfigError, match=rf"allowed 400 / k for k = 1..{MAX_FRAME_STEP}"):
        frame_step(0.0025, 1e-17)  # k = 4e19 did not fit the run file's int64 (an h5py TypeError after the build)
    assert frame_step(0.0025, 400.0 / MAX_FRAME_STEP)[1] == MAX_FRAME_STEP
    for kw, words in ((dict(usd_kinds=5), "usd_kinds = 5: give particle kind names"), (dict(name=".."), "name = '..': a file stem")):
        with pytest.raises(ConfigError, match=re.escape(words)):
            Recorder(str(tmp_path / "out"), **kw)
    assert Recorder(str(tmp_path / "out"), usd_fields=None).usd_fields == ()  # None: no fields (was a TypeError)

    sim = warpmps.Simulation("dam_break_small", device="cpu")
    (tmp_path / "a_folder").mkdir()
    for call, words in (
        (lambda: sim.write(tmp_path / "run.frames.h5"), "is a frames file's name"),  # silently replaced a run's frames file
        (lambda: sim.write(tmp_path / "run.h5", "yes"), "checkpoint = 'yes' must be True or False"),
        (lambda: sim.write(tmp_path / "run.h5", True, 5), "status = 5: allowed None or 'running'"),
        (lambda: sim.write(5), "path = 5: give the run file's path"),
        (lambda: sim.write(tmp_path / "a_folder"), "is a folder"),
        (lambda: warpmps.Simulation.restart(5), "path = 5: give the run file's path"),  # an h5py TypeError
        (lambda: warpmps.Simulation.restart(tmp_path / "a_folder"), "is a folder"),  # IsADirectoryError
    ):
        with pytest.raises(ConfigError, match=re.escape(words)):
            call()
    assert not (tmp_path / "run.h5").exists() and not (tmp_path / "run.frames.h5").exists()

    # a bad device was recorded as a stability case's outcome; names that name nothing ran nothing
    for kw, words in ((dict(device="gpu"), "device = 'gpu' is not available here"), (dict(names=["nope"]), "'nope' is not a stability case"),
                      (dict(names="nope"), "names = 'nope': give a list"), (dict(names=[]), "names = []"),
                      (dict(quick="no"), "quick = 'no' must be True or False")):
        with pytest.raises(ConfigError, match=re.escape(words)):
            stability.run_all(out=str(tmp_path / "stab"), **kw)
    assert not (tmp_path / "stab").exists()


@pytest.mark.parametrize("args, words", [
    (["--changed-scene", "file"], "--changed-scene file needs --restart"),  # was ignored
    (["--usd-fields", ","], "--usd-fields = ',' names no field"),  # was taken as none (--usd-kinds , is refused)
    (["--usd-color", "none", "--usd-color-range", "0,1"], "--usd-color-range with --usd-color none"),  # the range was dropped
])
def test_run_options_that_would_be_ignored_are_refused(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert cli_main(["run", "dam_break_small", "--device", "cpu", "--quiet", "--duration", "0.01", "--out", str(out)] + args) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()
