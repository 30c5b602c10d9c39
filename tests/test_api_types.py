"""Strict types in the Python API: a value of the wrong type is refused with a ConfigError naming
the parameter, the value and what is allowed, before any work; numpy scalars are numbers (stored
as Python numbers); text is parsed only where it comes from the command line (strings=True)."""

import json
from dataclasses import dataclass

import numpy as np
import pytest

import warpmps
from warpmps import make_case
from warpmps.config import ConfigError, RunConfig, SolverConfig, check_range, check_types
from warpmps.simulation import resolve_device

from support import CPU_KERNELS, NO_CPU_REASON


# ---------------------------------------------------------------------------------- bool fields

@pytest.mark.parametrize("value", ["no", "false", "off", "true", "", 1, 0, 1.0, None])
def test_bool_field_refuses_non_bools(value):
    with pytest.raises(ConfigError, match=r"allow_tension = .* allowed a bool") as e:
        make_case("hydrostatic", allow_tension=value)
    assert repr(value) in str(e.value)


def test_bool_scene_field_refuses_an_int():
    with pytest.raises(ConfigError, match=r"deck_small_particles = 0 .*allowed a bool"):
        make_case("bridge_small", deck_small_particles=0)


@pytest.mark.parametrize("value, want", [(True, True), (False, False), (np.bool_(True), True), (np.bool_(False), False)])
def test_bool_field_takes_bools(value, want):
    c = make_case("hydrostatic", allow_tension=value)
    assert c.solver.allow_tension is want


@pytest.mark.parametrize("text, want", [("false", False), ("off", False), ("0", False), ("true", True), ("yes", True)])
def test_bool_text_parsed_from_the_command_line(text, want):
    c = make_case("hydrostatic", allow_tension=text, strings=True)
    assert c.solver.allow_tension is want


# ---------------------------------------------------------------------------------- int fields

@pytest.mark.parametrize("key, value", [("slab_layers", 2.5), ("slab_layers", 2.0), ("slab_layers", True), ("slab_layers", "3"),
                                        ("reorder_interval", 1.5), ("grid_dim", 100.7), ("neighbor_list_size", np.float64(64))])
def test_int_field_refuses_non_integers(key, value):
    with pytest.raises(ConfigError, match=rf"^{key} = .* allowed an int$"):
        make_case("dam_break_small", **{key: value})


def test_int_field_takes_numpy_integers():
    c = make_case("dam_break_small", slab_layers=np.int64(3), grid_dim=np.int32(64), reorder_interval=np.uint16(10))
    assert (c.scene.slab_layers, c.solver.grid_dim, c.solver.reorder_interval) == (3, 64, 10)
    assert all(type(v) is int for v in (c.scene.slab_layers, c.solver.grid_dim, c.solver.reorder_interval))


def test_int_text_parsed_from_the_command_line():
    assert make_case("dam_break_small", slab_layers="3", strings=True).scene.slab_layers == 3
    with pytest.raises(ConfigError, match="slab_layers = '2.5' is not a valid int"):
        make_case("dam_break_small", slab_layers="2.5", strings=True)


# ---------------------------------------------------------------------------------- float fields

def test_float_fields_take_numpy_scalars_as_python_numbers():
    c = make_case("dam_break", d0=np.float32(0.025), beta=np.float64(0.95), sound_speed=np.int64(30), duration=np.float32(0.1))
    assert c.scene.d0 == 0.025 and type(c.scene.d0) is float  # float32's shortest text, not 0.0250000004
    assert c.solver.beta == 0.95 and type(c.solver.beta) is float
    assert c.solver.sound_speed == 30 and type(c.solver.sound_speed) is int
    assert c.run.duration == pytest.approx(0.1) and type(c.run.duration) is float
    json.loads(c.to_json())  # Python numbers: the case serialises


@pytest.mark.parametrize("key, value", [("d0", "0.01"), ("beta", True), ("duration", "1"), ("nu", None), ("rho0", [1000.0])])
def test_float_field_refuses_non_numbers(key, value):
    with pytest.raises(ConfigError, match=rf"^{key} = .* allowed a number$"):
        make_case("dam_break_small", **{key: value})


def test_float_ranges_keep_their_messages():
    with pytest.raises(ConfigError, match=r"beta = 1.2 is out of range: allowed \(0, 1\)"):
        make_case("hydrostatic", beta=1.2)
    with pytest.raises(ConfigError, match=r"beta = 1.2 is out of range"):
        make_case("hydrostatic", beta=np.float64(1.2))


def test_check_range_takes_numpy_numbers():
    check_range("x", np.float32(0.5), 0.0, 1.0)
    check_range("n", np.int64(3), 1, 10)
    with pytest.raises(ConfigError, match="x = .* is out of range"):
        check_range("x", np.float32(1.5), 0.0, 1.0)
    for bad in (True, np.bool_(True), "0.5", None, float("nan")):
        with pytest.raises(ConfigError, match="must be a finite number"):
            check_range("x", bad, 0.0, 1.0)


# ---------------------------------------------------------------------------------- tuples, str, Optional

@pytest.mark.parametrize("value", ["0,0,-9.81", (0.0, 0.0, "-9.81"), (0.0, True, -9.81), None, -9.81])
def test_gravity_refuses_non_tuples(value):
    with pytest.raises(ConfigError, match=r"^gravity = "):
        make_case("dam_break_small", gravity=value)


@pytest.mark.parametrize("value", [(0, 0, -9.81), [0.0, 0.0, -9.81], np.array([0.0, 0.0, -9.81]),
                                   (np.float32(0), np.int64(0), np.float64(-9.81))])
def test_gravity_takes_three_numbers(value):
    g = make_case("dam_break_small", gravity=value).solver.gravity
    assert g == (0.0, 0.0, -9.81) and all(type(v) is float for v in g)


def test_gravity_text_parsed_from_the_command_line():
    assert make_case("dam_break_small", gravity="0,0,-9.81", strings=True).solver.gravity == (0.0, 0.0, -9.81)
    with pytest.raises(ConfigError, match="gravity = .* must be three finite numbers"):
        make_case("dam_break_small", gravity=(0.0, -9.81))


def test_tuple_scene_field():
    c = make_case("hydrostatic", probe_depths=[0.05, np.float32(0.1)])
    assert c.scene.probe_depths == (0.05, 0.1)
    with pytest.raises(ConfigError, match="probe_depths = '0.05' .*allowed a tuple or list of numbers"):
        make_case("hydrostatic", probe_depths="0.05")


@pytest.mark.parametrize("key, value", [("eos", 1), ("collision", True), ("pressure_gradient", None), ("dt_mode", b"fixed")])
def test_str_field_refuses_non_strings(key, value):
    with pytest.raises(ConfigError, match=rf"^{key} = .* allowed a string$"):
        make_case("dam_break_small", **{key: value})


def test_str_field_takes_strings():
    assert make_case("dam_break_small", eos=np.str_("tait")).solver.eos == "tait"


def test_optional_fields():
    c = make_case("dam_break_small", sound_speed=None, width=None, speed_limit=np.float32(5.0))  # typing.Optional / X | None
    assert c.solver.sound_speed > 0 and c.scene.width is None
    assert c.solver.speed_limit == 5.0 and type(c.solver.speed_limit) is float
    c = make_case("dam_break_small", width=np.float64(0.08))
    assert c.scene.width == 0.08 and type(c.scene.width) is float
    with pytest.raises(ConfigError, match=r"^sound_speed = '30' .*allowed a number or None$"):
        make_case("dam_break_small", sound_speed="30")
    with pytest.raises(ConfigError, match=r"^width = True .*allowed a number or None$"):
        make_case("dam_break_small", width=True)
    assert make_case("dam_break_small", width="none", strings=True).scene.width is None


def test_direct_construction_is_checked():
    with pytest.raises(ConfigError, match="grid_dim = 100.7 .*allowed an int"):
        SolverConfig(grid_dim=100.7)
    with pytest.raises(ConfigError, match="allow_tension = 'false' .*allowed a bool"):
        SolverConfig(allow_tension="false")
    with pytest.raises(ConfigError, match="duration = '1' .*allowed a number"):
        RunConfig(duration="1")
    cfg = SolverConfig(beta=np.float32(0.5), grid_dim=np.int64(64))
    assert (type(cfg.beta), type(cfg.grid_dim)) == (float, int)
    assert type(RunConfig(output_interval=np.float32(0.01)).output_interval) is float


# ---------------------------------------------------------------------------------- a user's scene

@dataclass(frozen=True)
class CountedParams:
    d0: float = 0.04
    layers: int = 4
    wet: bool = True

    def __post_init__(self):  # checks no types itself: make_case must have done it
        assert type(self.layers) is int and type(self.wet) is bool and type(self.d0) is float


class Counted(warpmps.Scene):
    name = "counted_types_test"
    description = "a user scene (types test)"
    Params = CountedParams

    def reference_speed(self, p, solver):
        return 1.0

    def build(self, b, p, solver):
        raise AssertionError("not built here")


def test_user_scene_params_are_checked_before_construction():
    with pytest.raises(ConfigError, match="layers = 2.5 .*allowed an int"):
        make_case(Counted(), layers=2.5)
    with pytest.raises(ConfigError, match="wet = 'no' .*allowed a bool"):
        make_case(Counted(), wet="no")
    c = make_case(Counted(), layers=np.int8(2), wet=np.bool_(False), d0=np.float32(0.05))
    assert (c.scene.layers, c.scene.wet, c.scene.d0) == (2, False, 0.05)
    assert make_case(Counted(), wet="off", layers="3", strings=True).scene == CountedParams(layers=3, wet=False)


def test_check_types_passes_unchecked_annotations_and_unknown_keys():
    @dataclass
    class P:
        a: object = None
        b: list = None

    assert check_types(P, {"a": "x", "b": (1,), "c": 2.5}) == {"a": "x", "b": (1,), "c": 2.5}


# ---------------------------------------------------------------------------------- Simulation

def test_simulation_none_names_the_case():
    with pytest.raises(ConfigError, match="case = None.*dam_break_small"):
        warpmps.Simulation(None, device="cpu")


@pytest.mark.parametrize("device", ["gpu", "cuda:99", "cpu:1", 0])
def test_unknown_device(device):
    with pytest.raises(ConfigError, match=rf"device = {device!r} is not available here: allowed 'cpu'"):
        resolve_device(device)


def test_cuda_device_without_cuda():
    import warp as wp

    if wp.is_cuda_available():
        pytest.skip("a CUDA device is present")
    with pytest.raises(ConfigError, match=r"^device = 'cuda:0' is not available here: allowed 'cpu'$"):
        resolve_device("cuda:0")
    with pytest.raises(ConfigError, match="device = 'cuda' was asked for"):
        resolve_device("cuda")
    assert resolve_device("cpu").is_cpu and resolve_device(wp.get_device("cpu")).is_cpu


@pytest.fixture(scope="module")
def sim():
    if not CPU_KERNELS:
        pytest.skip(NO_CPU_REASON)
    return warpmps.Simulation("dam_break_small", device="cpu")


@pytest.mark.parametrize("n", [0, -5, "3", 2.0, True, None])
def test_step_refuses_bad_counts(sim, n):
    steps = sim.steps
    with pytest.raises(ConfigError, match=rf"^n = {n!r} is not a number of steps: allowed an int >= 1$"):
        sim.step(n)
    assert sim.steps == steps


def test_step_takes_numpy_ints(sim):
    steps = sim.steps
    sim.step(np.int64(2))
    assert sim.steps == steps + 2


@pytest.mark.parametrize("duration", ["0.01", True, [0.01]])
def test_run_refuses_non_numbers(sim, duration):
    t = sim.time
    with pytest.raises(ConfigError, match=r"^duration = .* must be a number of seconds > 0"):
        sim.run(duration)
    assert sim.time == t


@pytest.mark.parametrize("duration", [0.0, -1.0, np.float64(0.0), float("inf")])
def test_run_refuses_bad_numbers(sim, duration):
    with pytest.raises(ConfigError, match=r"^duration = .* is out of range: allowed \[1e-09, inf\) s"):
        sim.run(duration)


def test_run_takes_numpy_numbers(sim):
    t = sim.time
    sim.run(np.float32(0.0005))
    assert sim.time == pytest.approx(t + 0.0005, abs=1e-6)
