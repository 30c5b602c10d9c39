"""Configuration: frozen dataclasses, validated when constructed, with string options.

``SolverConfig`` holds the numerical method; each built-in case adds its own scene parameters
(see :mod:`warpmps.scenes`). ``Case`` joins both with the run settings, and is what the API and
the CLI build and run. Every value is in SI units.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import threading
import types
import math
import numbers
import typing
from dataclasses import dataclass, field, fields

import numpy as np

# Largest sound-speed number accepted (courant_sound, and a fixed dt as a multiple of d0 / c). The
# brief (section 3) gives C about 0.1-0.25 for explicit pressure; measured here (2026-12-17,
# benchmarks/sound_courant.py, docs/stability.md "How large a step"): the dam break and still
# water keep their errors up to C = 1.0, still water starts to move at 1.5 and the dam break fails
# its bound from 2.0; bridge_small passed up to 0.6, the largest it was run at. The bound is half
# the largest value the two validation cases passed.
SOUND_COURANT_BOUND = 0.5

# The smallest time step accepted (s). The step dt is float32 on the device: a step from tiny
# numbers (dt_max = 1e-45, or courant_sound d0 / c with c = 1e30 m/s) rounds to 0 and the run
# would never end. Below 1 ns no hydraulic case at any d0 the scenes accept needs to go.
DT_MIN = 1.0e-9


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the parameter and the allowed range."""


_RECORDED = threading.local()


@contextlib.contextmanager
def recording_checks():
    """Record the ranges and choices that check_range / check_choice enforce while inside:
    yields {name: [("range", lo, hi, lo_open, hi_open) or ("choice", choices), ...]} (how
    :func:`warpmps.parameters` lists allowed ranges)."""
    outer = getattr(_RECORDED, "checks", None)
    _RECORDED.checks = {}
    try:
        yield _RECORDED.checks
    finally:
        _RECORDED.checks = outer


def _record(name, check):
    checks = getattr(_RECORDED, "checks", None)
    if checks is not None:
        checks.setdefault(name, []).append(check)


def range_text(lo=None, hi=None, lo_open=False, hi_open=False) -> str:
    """The interval as text: ``(0, 1]``, ``[2, inf)``."""
    left = "(" if lo_open or lo is None else "["
    right = ")" if hi_open or hi is None else "]"
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}{right}"


def check_range(name, value, lo=None, hi=None, lo_open=False, hi_open=False, set_by=None):
    """Raise ConfigError unless lo (<|<=) value (<|<=) hi, naming the parameter and the range.

    ``set_by`` names what the bounds are made of when they come from other parameters (for
    example ``"feeder_x to channel_length - weir_thickness - deck_length"``), so that a value out
    of range because another parameter moved its bound says which one."""
    _record(name, ("range", lo, hi, lo_open, hi_open))
    if not _is_real(value) or not math.isfinite(value):
        raise ConfigError(f"{name} = {value!r} must be a finite number")
    bad = (lo is not None and (value <= lo if lo_open else value < lo)) or (
        hi is not None and (value >= hi if hi_open else value > hi)
    )
    if bad:
        why = f" ({set_by})" if set_by else ""
        raise ConfigError(f"{name} = {value!r} is out of range: allowed {range_text(lo, hi, lo_open, hi_open)}{why}")


def check_optional_range(name, value, lo=None, hi=None, lo_open=False, hi_open=False, set_by=None):
    """None, or check_range: the range is recorded (with None allowed) even when value is None,
    so :func:`warpmps.parameters` shows it at a None default."""
    _record(name, ("none",))
    if value is None:
        _record(name, ("range", lo, hi, lo_open, hi_open))
        return
    check_range(name, value, lo, hi, lo_open, hi_open, set_by)


def check_vector(name, value, unit="m", nonzero=False, note=None):
    """value as a float64 array of three finite numbers (not all 0 with ``nonzero``); ConfigError
    naming the parameter, its unit and ``note`` (what else it must be) otherwise."""
    try:
        a = np.asarray(value, np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or (nonzero and not np.any(a)):
        raise ConfigError(f"{name} = {value!r} must be three finite numbers{', not all 0' if nonzero else ''} ({unit})"
                          + (f"; {note}" if note else ""))
    return a


def check_choice(name, value, choices):
    _record(name, ("choice", tuple(choices)))
    if value not in choices:
        raise ConfigError(f"{name} = {value!r} is not allowed: choose one of {', '.join(map(repr, choices))}")


# ---------------------------------------------------------------------------------- types

def _is_bool(value) -> bool:
    return isinstance(value, (bool, np.bool_))


def _is_real(value) -> bool:
    """A real number (Python or numpy int or float), not a bool."""
    return isinstance(value, numbers.Real) and not _is_bool(value)


def _resolve(annotation):
    return annotation if not isinstance(annotation, str) else eval(annotation, vars(typing))  # noqa: S307


def _allowed_text(ann) -> str:
    """What a value of the annotation may be, in words (for the messages)."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_allowed_text(a) for a in args)
    if ann is type(None):
        return "None"
    if ann is bool:
        return "a bool (True or False)"
    if ann is int:
        return "an int"
    if ann is float:
        return "a number"
    if ann is str:
        return "a string"
    if ann is tuple:
        return "a tuple or list of numbers"
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a tuple or list, each {_allowed_text(args[0])}"
        return f"a tuple or list of {len(args)} values ({', '.join(_allowed_text(a) for a in args)})"
    if origin is typing.Literal:
        return "one of " + ", ".join(map(repr, args))
    return getattr(ann, "__name__", str(ann))


class _Mismatch(Exception):
    pass


def _convert(value, ann):
    """``value`` as a value of the annotation ``ann`` (numpy scalars as Python numbers), or raise
    _Mismatch. Annotations other than bool, int, float, str, tuple (bare, tuple[X, ...],
    tuple[X, Y, Z]), Literal and unions (Optional) of them are not checked."""
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for a in args:  # exact types first: an int stays an int in ``int | float``
            if a is not type(None):
                try:
                    return _convert(value, a)
                except _Mismatch:
                    pass
        raise _Mismatch
    if ann is type(None):
        if value is None:
            return None
        raise _Mismatch
    if ann is bool:
        if _is_bool(value):
            return bool(value)
        raise _Mismatch
    if ann is int:
        if isinstance(value, numbers.Integral) and not _is_bool(value):
            return int(value)
        raise _Mismatch
    if ann is float:
        if not _is_real(value):
            raise _Mismatch
        if type(value) in (int, float):
            return value
        if isinstance(value, numbers.Integral):
            return int(value)
        if isinstance(value, np.floating) and value.dtype.itemsize < 8:
            return float(str(value))  # np.float32(0.025) is 0.025 (its shortest text), not 0.0250000004
        return float(value)
    if ann is str:
        if isinstance(value, str):
            return str(value)
        raise _Mismatch
    if ann is tuple or origin is tuple:
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = value.tolist()
        if not isinstance(value, (tuple, list)):
            raise _Mismatch
        if ann is tuple:  # a bare tuple holds numbers (how parse_value reads one from text)
            return tuple(_convert(v, float) for v in value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0]) for v in value)
        if len(args) != len(value):
            raise _Mismatch
        return tuple(_convert(v, a) for v, a in zip(value, args))
    if origin is typing.Literal:
        if value in args:
            return value
        raise _Mismatch
    return value


def check_type(name, value, annotation):
    """``value`` checked against the field's annotation and converted (numpy scalars to Python
    int / float, a list or 1-D array for a tuple to a tuple); raise ConfigError naming the
    parameter, the value and what is allowed. No text is parsed: a string is a value only of a
    str field (text from the command line goes through :func:`parse_value` first)."""
    ann = _resolve(annotation)
    try:
        return _convert(value, ann)
    except _Mismatch:
        raise ConfigError(f"{name} = {value!r} has the wrong type ({type(value).__name__}): allowed {_allowed_text(ann)}") from None


def check_types(cls, values: dict) -> dict:
    """The ``values`` (field name -> value) of the dataclass ``cls`` checked against its field
    annotations (:func:`check_type`), converted; keys that are not fields are passed through."""
    hints = _field_types_cached(cls)
    return {k: check_type(k, v, hints[k]) if k in hints else v for k, v in values.items()}


def check_fields(obj):
    """Check (and convert, in place) every field of the frozen dataclass instance ``obj`` against
    its annotation: the first line of a ``__post_init__``."""
    hints = _field_types_cached(type(obj))
    for f in fields(obj):
        value = getattr(obj, f.name)
        checked = check_type(f.name, value, hints[f.name])
        if checked is not value:
            object.__setattr__(obj, f.name, checked)


@dataclass(frozen=True)
class SolverConfig:
    """Numerical method of the explicit-MPS solver.

    Attributes:
        eos: equation of state of the explicit pressure, linear or Tait. With ``"linear"``,
            p = c^2 rho0 (n - n0)/n0; with ``"tait"``, p = rho0 c^2 / gamma ((n/n0)^gamma - 1),
            gamma = ``tait_gamma``.
        tait_gamma: exponent gamma of the Tait equation of state. Used with ``eos="tait"`` only.
        allow_tension: keep negative EOS pressures of interior particles. Interior means
            n >= beta n0; when off, negative pressures are set to 0.
        pressure_gradient: form of the pressure gradient term of the momentum equation. The
            choices: ``"standard"``, eq. 2 with p_j - p_hat_i (Koshizuka & Oka); ``"symmetric"``,
            eq. 2 with p_i + p_j (Oochi et al. 2010); ``"conservative"`` (the default), the
            symmetric form with the gradient weight r_e/r, whose pair forces derive from the EOS
            energy. Eq. 2's forms pump energy into still water, see docs/validation.md.
        beta: free-surface threshold: n < beta n0 means free surface, p = 0.
        re_ratio: influence radius of number density and gradient, over the diameter.
        re_lap_ratio: influence radius of the Laplacian, over the diameter.
        rho0 [kg/m^3]: water density.
        nu [m^2/s]: kinematic viscosity.
        gravity [m/s^2]: gravitational acceleration vector, any direction.
        gravity_ramp [s]: gravity is ramped in smoothly over this time from t = 0; 0: at once.
            The ramp (a smoothstep) lets water released from a lattice settle without a
            pressure shock.
        sound_speed [m/s]: numerical sound speed c; None: 10x the case's reference flow speed.
            The dataclass default is None and the case fills it in; a given value must be > 0.
        damping_time [s]: relax the initial state by velocity damping until this time; 0: never.
        damping_tau [s]: time scale tau of that damping, a = -u / tau.
        artificial_viscosity: alpha of the viscous pair pressure for approaching pairs; 0: off.
            It keeps explicit pressure from pumping energy into still water.
        collision: the Koshizuka & Oka collision model on the predicted state, on or off. It
            keeps explicit pressure from letting particles cluster.
        collision_distance: pairs closer than this times (d_i + d_j)/2 collide.
        restitution: restitution coefficient of the collision model.
        dt_mode: time step from the stability limits (adaptive), or fixed at dt. With
            ``"adaptive"`` dt follows the CFL, sound-speed and viscous limits, on the device.
        dt [s]: the fixed time step; None, or in [1e-9, 0.5 d0 / c]. Required with
            dt_mode="fixed", refused without it.
        courant: flow-speed CFL number, dt <= courant d0 / u_max.
        courant_sound: sound-speed number, dt <= courant_sound d0 / c (that step must be >= 1e-9 s).
        courant_viscous: viscous number, dt <= courant_viscous d0^2 / nu.
        dt_max [s]: largest adaptive step; >= 1e-9 (DT_MIN, as for every step).
        speed_limit [m/s]: guard bound on particle speed; None (the sound speed), or > 0.
        wall_penetration: "on" (a water particle whose new position lies inside a wall or dummy
            cell is put back on the solid's surface, kernels/wall_penetration.py) or "off".
        on_escape: what the guard does with a water particle that leaves the domain or goes
            non-finite: "remove" (it is removed and counted: series ``particles_escaped`` and
            ``escaped_mass``) or "stop" (the run stops, as for any other trip).
        escape_burst: with "remove", more than this many escapes in one step stop the run (a
            blow-up, not a splash); >= 0.
        escape_warn_fraction: with "remove", a warning once the escaped mass passes this fraction
            of the water mass, present plus escaped (in a closed tank, the initial water mass; with
            an inflow it grows with the water let in, and water taken out by an outflow leaves it); [0, 1].
        domain_margin [m]: guard domain = the scene's bounding box grown by this; None, or >= 0.
            None: 25 % of the box's largest side, or the scene's own margin (friction_slide: the
            wall length). The bridge scenes use twice their fall length whatever is given here.
        contact_stiffness: k of the solid contact pressure p_c = k rho0 c^2 (d_ij / r - 1). It
            acts between body particles and other bodies' or boundary particles; 1: the water's
            stiffness.
        contact_damping: zeta, the normal damping of a contact as a fraction of critical.
        friction_mu: friction coefficient mu of eq. 9; 0: no friction stage.
        friction_gamma: contact-area parameter gamma of eq. 9 (area gamma pi d^2). With the
            defaults mu gamma pi = 0.157 (the paper's value).
        reorder_interval: reorder particle arrays by cell every this many steps; 0: never.
        grid_dim: hash-grid size per axis, in cells (on the CPU the most per axis: an axis gets
            only the cells the guard box spans, plus a margin; Solver.grid_dims).
        grid_cell_fraction: hash-grid cell size as a fraction of the largest query radius. A
            value of 1 visits 3 x 3 x 3 cells per query, 0.5 visits 5 x 5 x 5 smaller ones (fewer
            candidates to test; see benchmarks/throughput.py --cell-fraction).
        neighbor_list_size: slots per particle of the step's neighbour list; 0: no list. The
            list is built once per step on x(t) and used by viscosity, number density, p_hat and
            the pressure gradient; with 0 every pass queries the hash grid. A particle with more
            neighbours than this is handled by the grid: the size changes speed, not the pairs.
        neighbor_skin: the neighbour list's skin, a fraction of the largest particle diameter.
            The list holds pairs within the largest influence radius plus the skin; on x* a
            particle keeps using it while its own move plus the largest move is within the skin
            (else that particle's passes query the hash grid).
        neighbor_rebuild: when the neighbour list is rebuilt: every step, or once particles moved.
            With ``"every_step"`` the list is built on every step's x(t); with ``"when_moved"`` it
            is kept until a particle has moved more than half the skin from where it was built, or
            an emitter has added or converted particles (the built-in inflow, outflow and feeder
            keep the list valid; a scene's own emitter that does not declare so rebuilds it every step).
        term_options: settings of the step's optional terms, term name -> {option: value}. Each
            such term declares its options in its own module (warpmps/terms/, e.g. ``shifting``);
            they are checked when the solver is built. Empty: every optional term at its default.
    """

    eos: str = "linear"
    tait_gamma: float = 7.0
    allow_tension: bool = False
    pressure_gradient: str = "conservative"
    beta: float = 0.97
    re_ratio: float = 2.1
    re_lap_ratio: float = 2.1
    rho0: float = 1000.0
    nu: float = 1.0e-6
    gravity: tuple = (0.0, 0.0, -9.81)
    gravity_ramp: float = 0.0
    sound_speed: typing.Optional[float] = None
    damping_time: float = 0.0
    damping_tau: float = 0.02
    artificial_viscosity: float = 0.02
    collision: str = "on"
    collision_distance: float = 0.5
    restitution: float = 0.2
    dt_mode: str = "adaptive"
    dt: typing.Optional[float] = None
    courant: float = 0.2
    courant_sound: float = 0.2
    courant_viscous: float = 0.125
    dt_max: float = 1.0e-3
    speed_limit: typing.Optional[float] = None
    wall_penetration: str = "on"
    on_escape: str = "remove"
    escape_burst: int = 16
    escape_warn_fraction: float = 0.01
    domain_margin: typing.Optional[float] = None
    contact_stiffness: float = 1.0
    contact_damping: float = 0.05
    friction_mu: float = 0.25
    friction_gamma: float = 0.2
    reorder_interval: int = 200
    grid_dim: int = 128
    grid_cell_fraction: float = 1.0
    neighbor_list_size: int = 64
    neighbor_skin: float = 0.1
    neighbor_rebuild: str = "when_moved"
    term_options: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        check_fields(self)
        if not isinstance(self.term_options, dict) or not all(isinstance(k, str) and isinstance(v, dict) for k, v in self.term_options.items()):
            raise ConfigError(f"term_options = {self.term_options!r}: allowed a dict of term name -> dict of that term's options "
                              "(e.g. {'shifting': {'coefficient': 0.01}})")
        check_choice("eos", self.eos, ("linear", "tait"))
        check_range("tait_gamma", self.tait_gamma, 1.0, 10.0)
        check_choice("pressure_gradient", self.pressure_gradient, ("symmetric", "standard", "conservative"))
        check_range("beta", self.beta, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("re_ratio", self.re_ratio, 1.0, 5.0, lo_open=True)
        check_range("re_lap_ratio", self.re_lap_ratio, 1.0, 5.0, lo_open=True)
        check_range("rho0", self.rho0, 0.0, None, lo_open=True)
        check_range("nu", self.nu, 0.0, None)
        g = self.gravity  # a tuple of numbers (check_fields)
        if len(g) != 3 or not all(math.isfinite(v) for v in g):
            raise ConfigError(f"gravity = {self.gravity!r} must be three finite numbers (m/s^2)")
        object.__setattr__(self, "gravity", tuple(float(v) for v in g))
        check_range("gravity_ramp", self.gravity_ramp, 0.0, None)
        check_optional_range("sound_speed", self.sound_speed, 0.0, None, lo_open=True)
        check_range("damping_time", self.damping_time, 0.0, None)
        check_range("damping_tau", self.damping_tau, 0.0, None, lo_open=True)
        check_range("artificial_viscosity", self.artificial_viscosity, 0.0, 1.0)
        check_choice("collision", self.collision, ("on", "off"))
        check_range("collision_distance", self.collision_distance, 0.0, 1.0, lo_open=True)
        check_range("restitution", self.restitution, 0.0, 1.0)
        check_choice("dt_mode", self.dt_mode, ("adaptive", "fixed"))
        if self.dt_mode == "fixed":
            if self.dt is None:
                raise ConfigError(f"dt must be given when dt_mode = 'fixed': allowed [{DT_MIN:g}, 0.5 d0 / c] s")
        elif self.dt is not None:
            raise ConfigError(f"dt = {self.dt!r} s is used only with dt_mode = 'fixed' (dt_mode is 'adaptive'): "
                              "give dt_mode = 'fixed' too, or leave dt out and cap the adaptive step with dt_max")
        check_optional_range("dt", self.dt, DT_MIN, None)
        check_range("courant", self.courant, 0.0, 1.0, lo_open=True)
        check_range("courant_sound", self.courant_sound, 0.0, SOUND_COURANT_BOUND, lo_open=True)
        check_range("courant_viscous", self.courant_viscous, 0.0, 0.25, lo_open=True)
        check_range("dt_max", self.dt_max, DT_MIN, None)
        check_optional_range("speed_limit", self.speed_limit, 0.0, None, lo_open=True)
        check_choice("wall_penetration", self.wall_penetration, ("on", "off"))
        check_choice("on_escape", self.on_escape, ("remove", "stop"))
        check_range("escape_burst", self.escape_burst, 0, None)
        check_range("escape_warn_fraction", self.escape_warn_fraction, 0.0, 1.0)
        check_optional_range("domain_margin", self.domain_margin, 0.0, None)
        check_range("contact_stiffness", self.contact_stiffness, 0.0, 100.0, lo_open=True)
        check_range("contact_damping", self.contact_damping, 0.0, 2.0)
        check_range("friction_mu", self.friction_mu, 0.0, 2.0)
        check_range("friction_gamma", self.friction_gamma, 0.0, 1.0, lo_open=True)
        check_range("reorder_interval", self.reorder_interval, 0, None)
        check_range("grid_dim", self.grid_dim, 8, 1024)
        check_range("grid_cell_fraction", self.grid_cell_fraction, 0.25, 1.0)
        check_range("neighbor_list_size", self.neighbor_list_size, 0, 1024)
        check_range("neighbor_skin", self.neighbor_skin, 0.0, 1.0, lo_open=True)
        check_choice("neighbor_rebuild", self.neighbor_rebuild, ("every_step", "when_moved"))
        if self.term_options:  # names and options checked here, before any build (the solver uses the same check)
            from .solver import term_options_of

            term_options_of(self.term_options)

    def check_time_step(self, d0: float, sound_speed: float):
        """Reject a fixed dt above the stability bound SOUND_COURANT_BOUND d0 / c (the bound is
        recorded for :func:`warpmps.parameters` whatever the mode)."""
        bound = SOUND_COURANT_BOUND * d0 / sound_speed
        _record("dt", ("range", DT_MIN, bound, False, False))
        if self.dt_mode == "fixed":
            if self.dt > bound * (1.0 + 1e-9):
                raise ConfigError(
                    f"dt = {self.dt:g} s is above the stability bound: allowed (0, {bound:.6g}] s "
                    f"({SOUND_COURANT_BOUND:g} d0 / c with d0 = {d0:g} m, c = {sound_speed:g} m/s)"
                )

    def check_step_floor(self, d0: float, sound_speed: float):
        """Refuse an adaptive step whose limits fall below DT_MIN (float32 would round it to 0 and
        the run would never end). Checked when the solver is built, after the scene: a d0 so fine
        that its step is below 1 ns is refused first by the memory checks, which suggest a d0."""
        if self.dt_mode != "adaptive":
            return
        sound = self.courant_sound * d0 / sound_speed
        if sound < DT_MIN:
            raise ConfigError(f"the sound-speed step courant_sound d0 / c = {self.courant_sound:g} x {d0:g} m / {sound_speed:g} m/s "
                              f"= {sound:.3g} s is below {DT_MIN:g} s: raise courant_sound (allowed (0, {SOUND_COURANT_BOUND:g}]) "
                              "or d0, or lower the sound speed c (sound_speed; when not given, 10x the case's reference flow speed, "
                              "which its sizes set)")
        u_top = self.speed_limit if self.speed_limit is not None else sound_speed  # the guard stops a run above it
        flow = self.courant * d0 / u_top
        if flow < DT_MIN:
            raise ConfigError(f"the flow-speed step courant d0 / u at the largest speed the guard lets through, {self.courant:g} x {d0:g} m / "
                              f"{u_top:g} m/s = {flow:.3g} s, is below {DT_MIN:g} s: raise courant (allowed (0, 1])"
                              + (" or lower speed_limit" if self.speed_limit is not None else " or lower the sound speed c"))
        if self.nu > 0.0:
            viscous = self.courant_viscous * d0 * d0 / self.nu
            if viscous < DT_MIN:
                raise ConfigError(f"the viscous step courant_viscous d0^2 / nu = {self.courant_viscous:g} x ({d0:g} m)^2 / "
                                  f"{self.nu:g} m^2/s = {viscous:.3g} s is below {DT_MIN:g} s: lower nu or raise courant_viscous "
                                  "(allowed (0, 0.25])")


def _parse_numbers(text: str) -> tuple:
    """``"(0, 0, -9.81)"``, ``"[0, 0, -9.81]"`` or ``"0,0,-9.81"`` -> a tuple of floats; unbalanced or
    nested brackets raise ValueError (``"(0,0,-9.81"`` is a typing slip, not a vector)."""
    t = text.strip()
    pairs = {"(": ")", "[": "]"}
    if t[:1] in pairs:
        if t[-1:] != pairs[t[0]]:
            raise ValueError(text)
        t = t[1:-1]
    if any(c in t for c in "()[]"):
        raise ValueError(text)
    return tuple(float(v) for v in t.split(","))


def parse_value(name: str, text: str, annotation):
    """Turn the text of ``--set name=text`` into a value of the field's type. For an optional field
    (default None) the text ``none``, ``null`` or nothing at all gives None: the case's default."""
    ann = annotation if not isinstance(annotation, str) else eval(annotation, vars(typing))  # noqa: S307
    origin = typing.get_origin(ann)
    args = typing.get_args(ann)
    optional = origin in (typing.Union, types.UnionType) and type(None) in args
    if optional:
        if text.strip().lower() in ("none", "null", ""):
            return None
        ann = next(a for a in args if a is not type(None))
    try:
        if ann is bool:
            low = text.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError(text)
        if ann is int:
            return int(text)
        if ann is float:
            return float(text)
        if ann is str:
            return text
        if ann is tuple or typing.get_origin(ann) is tuple:
            return _parse_numbers(text)
    except ValueError:
        form = " (numbers separated by commas, e.g. 0,0,-9.81 or (0, 0, -9.81))" if (
            ann is tuple or typing.get_origin(ann) is tuple) else ""
        raise ConfigError(f"{name} = {text!r} is not a valid {getattr(ann, '__name__', ann)}{form}") from None
    raise ConfigError(f"{name}: cannot parse values of type {ann}")


def field_types(cls) -> dict:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in fields(cls)}


@functools.lru_cache(maxsize=256)
def _field_types_cached(cls) -> dict:
    """field_types, once per class (SolverConfig is checked whenever one is made); not to be changed."""
    return field_types(cls)


def to_dict(obj) -> dict:
    return dataclasses.asdict(obj)


def to_json(obj) -> str:
    return json.dumps(to_dict(obj), sort_keys=True)


@dataclass(frozen=True)
class RunConfig:
    """Run settings: simulated duration (s) and output interval (s) of the series.

    Attributes:
        duration [s]: simulated time of a run. It is what ``Simulation.run()`` and ``warpmps run``
            advance by unless given another duration.
        output_interval [s]: interval of the diagnostic series samples. A sample is taken at every
            multiple of it (and at the end of a run that ends between them); time-averaged
            diagnostics average over one interval. The USD stage and ``frames.h5`` get a frame
            every k-th sample, fps = 1 / (k output_interval) (k: the smallest whole number giving
            fps <= 50, unless the Recorder's ``fps`` is given, which must be of that form). Run-file
            checkpoints (every ``checkpoint_interval``, default a tenth of the run) are written at
            the first sample at or past each due time, and at the end.
    """

    duration: float = 1.0
    output_interval: float = 0.01

    def __post_init__(self):
        check_fields(self)
        check_range("duration", self.duration, 1e-9, None)
        check_range("output_interval", self.output_interval, 1e-7, None)


@dataclass(frozen=True)
class Case:
    """A case ready to run: its name, scene parameters, solver and run settings, and the
    :class:`warpmps.Scene` that builds it (``definition``; None: the registered case ``name``)."""

    name: str
    scene: typing.Any
    solver: SolverConfig = field(default_factory=SolverConfig)
    run: RunConfig = field(default_factory=RunConfig)
    definition: typing.Any = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict:
        return {"case": self.name, "scene": to_dict(self.scene), "solver": to_dict(self.solver), "run": to_dict(self.run)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)
