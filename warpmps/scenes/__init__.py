"""Built-in cases. ``make_case(name, **overrides)`` returns a validated :class:`warpmps.config.Case`.

Each case module defines a frozen ``Params`` dataclass (scene geometry, with ``d0``), a
``DESCRIPTION``, default solver and run settings, the flow speed used for the default sound speed
(c = 10 x that speed), and ``build(case, device)`` returning a :class:`Setup`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..config import Case, ConfigError, RunConfig, SolverConfig, field_types, parse_value
from . import bridge, dam_break, floating_log, friction_slide, hydrostatic, log_drop


@dataclass
class Setup:
    """What a case builds: the model, its initial state, diagnostics and root attributes."""

    model: object
    state: object
    diagnostics: list = field(default_factory=list)
    attrs: dict = field(default_factory=dict)
    body_names: list = field(default_factory=list)
    post_stages: list = field(default_factory=list)  # stages after the commit: inflow, outflow, feeder
    body_fates: object = None  # callable(sim) -> one string per body, written as /bodies/fate
    body_shapes: list = None  # per body (rest offsets [N, 3] m, diameters [N] m), for bodies without particles at the start


@dataclass(frozen=True)
class CaseSpec:
    name: str
    description: str
    params: type
    solver_defaults: dict
    run_defaults: dict
    reference_speed: callable
    build: callable
    scene_solver_defaults: callable = None
    scene_defaults: dict = None  # scene parameters that differ from the Params defaults (variants of one scene)


CASES = {
    "hydrostatic": CaseSpec("hydrostatic", hydrostatic.DESCRIPTION, hydrostatic.Params, hydrostatic.SOLVER_DEFAULTS,
                            hydrostatic.RUN_DEFAULTS, hydrostatic.reference_speed, hydrostatic.build),
    "dam_break": CaseSpec("dam_break", dam_break.DESCRIPTION, dam_break.Params, dam_break.SOLVER_DEFAULTS,
                          dam_break.RUN_DEFAULTS, dam_break.reference_speed, dam_break.build),
    "dam_break_3d": CaseSpec("dam_break_3d", dam_break.DESCRIPTION_3D, dam_break.Params3D, dam_break.SOLVER_DEFAULTS,
                             dam_break.RUN_DEFAULTS, dam_break.reference_speed, dam_break.build),
    "floating_log": CaseSpec("floating_log", floating_log.DESCRIPTION, floating_log.Params, floating_log.SOLVER_DEFAULTS,
                             floating_log.RUN_DEFAULTS, floating_log.reference_speed, floating_log.build),
    "log_drop": CaseSpec("log_drop", log_drop.DESCRIPTION, log_drop.Params, log_drop.SOLVER_DEFAULTS,
                         log_drop.RUN_DEFAULTS, log_drop.reference_speed, log_drop.build),
    "friction_slide": CaseSpec("friction_slide", friction_slide.DESCRIPTION, friction_slide.Params, friction_slide.SOLVER_DEFAULTS,
                               friction_slide.RUN_DEFAULTS, friction_slide.reference_speed, friction_slide.build,
                               friction_slide.solver_defaults_for),
    "bridge": CaseSpec("bridge", bridge.DESCRIPTION, bridge.Params, bridge.SOLVER_DEFAULTS, bridge.RUN_DEFAULTS, bridge.reference_speed,
                       bridge.build, bridge.solver_defaults_for),
    "bridge_small": CaseSpec("bridge_small", bridge.DESCRIPTION_SMALL, bridge.Params, bridge.SOLVER_DEFAULTS, bridge.RUN_DEFAULTS_SMALL,
                             bridge.reference_speed, bridge.build, bridge.solver_defaults_for, bridge.SMALL_DEFAULTS),
}

DEFAULT_CASE = "dam_break"
"""What plain ``warpmps run`` runs (at the case's default, CI-sized resolution)."""


def case_names():
    return list(CASES)


def allowed_keys(name):
    spec = CASES[name]
    return {"scene": field_types(spec.params), "solver": field_types(SolverConfig), "run": field_types(RunConfig)}


def make_case(name: str, overrides: dict | None = None, strings: bool = False, **kwargs) -> Case:
    """Build a validated Case.

    Args:
        name: a built-in case (see ``case_names()``).
        overrides / kwargs: values for scene parameters (e.g. ``d0``), solver settings (e.g.
            ``sound_speed``, ``beta``) or run settings (``duration``, ``output_interval``), by key.
        strings: values are text (from ``--set KEY=VALUE``) and are parsed by the field's type.
    """
    if name not in CASES:
        raise ConfigError(f"case = {name!r} is unknown: choose one of {', '.join(CASES)}")
    spec = CASES[name]
    values = dict(overrides or {})
    values.update(kwargs)
    keys = allowed_keys(name)
    groups = {"scene": dict(spec.scene_defaults or {}), "solver": dict(spec.solver_defaults), "run": dict(spec.run_defaults)}
    for key, val in values.items():
        for group, types in keys.items():
            if key in types:
                groups[group][key] = parse_value(key, val, types[key]) if strings and isinstance(val, str) else val
                break
        else:
            allowed = sorted(set().union(*[set(t) for t in keys.values()]))
            raise ConfigError(f"unknown parameter {key!r} for case {name!r}: allowed keys are {', '.join(allowed)}")
    scene = spec.params(**groups["scene"])
    if spec.scene_solver_defaults is not None:  # solver settings that follow the scene (unless given)
        for key, val in spec.scene_solver_defaults(scene).items():
            groups["solver"].setdefault(key, val)
    solver = SolverConfig(**groups["solver"])
    if solver.sound_speed is None:
        solver = dataclasses.replace(solver, sound_speed=10.0 * spec.reference_speed(scene, solver))
    solver.check_time_step(scene.d0, solver.sound_speed)
    run = RunConfig(**groups["run"])
    return Case(name=name, scene=scene, solver=solver, run=run)


def build(case: Case, device):
    return CASES[case.name].build(case, device)
