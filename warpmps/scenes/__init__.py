"""Built-in cases, written on the public :class:`warpmps.Scene` API like any user scene.

``make_case(scene, **overrides)`` returns a validated :class:`warpmps.config.Case` for a case
name, a Scene (instance or subclass) or a scene file (``path/to/scene.py``); ``build(case,
device)`` runs the scene's ``build`` on a :class:`warpmps.SceneBuilder` and returns the
:class:`Setup` a Simulation runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..config import Case, ConfigError, RunConfig, SolverConfig, check_range, check_types, field_types, parse_value
from ..scene import Scene, as_scene, load_scene_file
from .bridge import BRIDGE, BRIDGE_SMALL
from .dam_break import DAM_BREAK, DAM_BREAK_3D, DAM_BREAK_SMALL
from .floating_log import FLOATING_LOG
from .friction_slide import FRICTION_SLIDE
from .hydrostatic import HYDROSTATIC
from .log_drop import LOG_DROP


@dataclass
class Setup:
    """What a scene builds: the model, its initial state, diagnostics and root attributes."""

    model: object
    state: object
    diagnostics: list = field(default_factory=list)
    attrs: dict = field(default_factory=dict)
    body_names: list = field(default_factory=list)
    post_stages: list = field(default_factory=list)  # stages after the commit: inflow, outflow, feeder
    body_fates: object = None  # callable(sim) -> one string per body, written as /bodies/fate
    body_shapes: list = None  # per body (rest offsets [N, 3] m, diameters [N] m), for bodies without particles at the start
    solids: dict = field(default_factory=dict)  # name -> (id_lo, id_hi) of the named solids
    part_names: list = field(default_factory=list)  # the boundary's named parts (SceneBuilder.part_names)
    particle_part: object = None  # int16 [initial particles]: each particle's part code by id (-1: none)
    memory_estimate: float = 0.0  # bytes of the particle arrays on the device (warpmps.memory)


CASES: dict = {s.name: s for s in (DAM_BREAK_SMALL, HYDROSTATIC, DAM_BREAK, DAM_BREAK_3D, FLOATING_LOG, LOG_DROP, FRICTION_SLIDE, BRIDGE, BRIDGE_SMALL)}
"""Case name -> Scene. warpmps.register_case adds to it."""

BUILTIN = frozenset(CASES)

DEFAULT_CASE = "dam_break_small"
"""What plain ``warpmps run`` runs: a dam break small enough to finish in about 20 s on one CPU core."""


def case_names():
    return list(CASES)


def resolve_scene(scene) -> Scene:
    """A Scene from a case name, a scene file path (``.py``), or a Scene instance or subclass."""
    if isinstance(scene, str):
        if scene.endswith(".py"):
            return load_scene_file(scene)
        if scene not in CASES:
            raise ConfigError(f"case = {scene!r} is unknown: choose one of {', '.join(CASES)}, or give a scene file (.py)")
        return CASES[scene]
    if scene is None:
        raise ConfigError(f"case = None: give a case name ({', '.join(CASES)}), a warpmps.Scene or a scene file (.py)")
    return as_scene(scene)


def scene_of(case: Case) -> Scene:
    if case.definition is not None:
        return case.definition
    if case.name not in CASES:
        raise ConfigError(f"case {case.name!r} is not registered here: register it with warpmps.register_case, or build the Case "
                          "with make_case(scene, ...)")
    return CASES[case.name]


def allowed_keys(scene):
    sc = resolve_scene(scene)
    return {"scene": field_types(sc.Params), "solver": field_types(SolverConfig), "run": field_types(RunConfig)}


def make_case(scene, overrides: dict | None = None, strings: bool = False, **kwargs) -> Case:
    """Build a validated Case.

    Args:
        scene: a case name (see ``case_names()``), a scene file (``.py``) or a :class:`warpmps.Scene`.
        overrides / kwargs: values for scene parameters (e.g. ``d0``), solver settings (e.g.
            ``sound_speed``, ``beta``) or run settings (``duration``, ``output_interval``), by key.
        strings: values are text (from ``--set KEY=VALUE``) and are parsed by the field's type.
            Otherwise no text is parsed: every value must be of its field's type (a bool field takes
            True / False, an int field an int, a float field a number, numpy scalars included), else
            ConfigError.
    """
    sc = resolve_scene(scene)
    name = sc.name
    values = dict(overrides or {})
    both = sorted(set(values) & set(kwargs))
    if both:  # the keyword used to win without a word
        k = both[0]
        raise ConfigError(f"{k} is given twice ({k}={values[k]!r} in overrides and {k}={kwargs[k]!r} as a keyword): give it once")
    values.update(kwargs)
    keys = allowed_keys(sc)
    groups = {"scene": dict(sc.param_defaults or {}), "solver": dict(sc.solver_defaults or {}), "run": dict(sc.run_defaults or {})}
    for key, val in values.items():
        for group, types in keys.items():
            if key in types:
                groups[group][key] = parse_value(key, val, types[key]) if strings and isinstance(val, str) else val
                break
        else:
            allowed = sorted(set().union(*[set(t) for t in keys.values()]))
            raise ConfigError(f"unknown parameter {key!r} for case {name!r}: allowed keys are {', '.join(allowed)}")
    # types first, by the fields' annotations (a user's Params checks only its ranges): bools are
    # bools, ints ints, numpy scalars become Python numbers; SolverConfig / RunConfig check their own
    groups["scene"] = check_types(sc.Params, groups["scene"])
    try:
        params = sc.Params(**groups["scene"])
        check_range("d0", params.d0, 1e-12, None)  # below a picometre the lattice arithmetic overflows; no scene means it
    except ConfigError:
        raise
    except (TypeError, ValueError) as e:  # a Params without a default for some field; a user's check raising ValueError
        raise ConfigError(f"case {name!r}: {e}") from None
    for key, val in sc.solver_defaults_for(params).items():  # solver settings that follow the scene (unless given)
        groups["solver"].setdefault(key, val)
    solver = SolverConfig(**groups["solver"])
    if solver.sound_speed is None:
        given = sc.reference_speed(params, solver)
        try:
            speed = float(given)
        except (TypeError, ValueError):
            raise ConfigError(f"case {name!r}: reference_speed returned {given!r}: it must return a speed in m/s > 0 "
                              "(or give sound_speed)") from None
        if not speed > 0:
            raise ConfigError(f"case {name!r}: reference_speed = {speed!r} m/s must be > 0 (or give sound_speed)")
        solver = dataclasses.replace(solver, sound_speed=10.0 * speed)
    solver.check_time_step(params.d0, solver.sound_speed)
    run = RunConfig(**groups["run"])
    builtin = name in BUILTIN and CASES.get(name) is sc
    return Case(name=name, scene=params, solver=solver, run=run, definition=None if builtin else sc)


def build(case: Case, device):
    """Run the case's scene on a fresh SceneBuilder and finalize it on ``device``."""
    from ..builder import SceneBuilder

    sc = scene_of(case)
    b = SceneBuilder(case.scene.d0, case.solver.rho0, device=device)
    b.domain_margin = case.solver.domain_margin
    sc.build(b, case.scene, case.solver)
    model, state = b.finalize(case.solver, case.solver.sound_speed, device, capacity=b.capacity, domain_margin=b.domain_margin)
    names = [bd["name"] for bd in b.bodies]
    return Setup(model, state, list(b.diagnostics), dict(b.attrs), body_names=names, post_stages=[e.stage for e in b.emitters],
                 body_fates=b.fates, body_shapes=b.body_shapes, solids=dict(b.solids), memory_estimate=b.memory_estimate,
                 part_names=list(b.part_names), particle_part=b.particle_part)
