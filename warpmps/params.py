"""Every parameter of a case, with its type, default, unit, allowed range and meaning.

``warpmps.parameters("dam_break")`` (and ``warpmps cases dam_break`` on the command line) lists
the scene parameters, run settings and solver settings of a case. Nothing here is written by hand
twice:

- the type and the default come from the dataclass fields, with the case's own defaults
  (``param_defaults``, ``solver_defaults``, ``solver_defaults_for``, ``run_defaults``) applied;
- the allowed range is the one the dataclass enforces: its ``__post_init__`` checks are recorded
  while the case's defaults are validated (:func:`warpmps.config.recording_checks`), so a bound
  that follows another parameter (``d0 <= column_width / 4``) is shown at the case's values;
- the unit and the meaning come from the class docstring's ``Attributes:`` section, one entry per
  field written ``name [unit]: meaning.`` (no brackets: dimensionless), inherited entries included.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass

from .config import RunConfig, SolverConfig, field_types, range_text, recording_checks

_ENTRY = re.compile(r"^(?P<name>[A-Za-z_][A-Za-z0-9_]*)\s*(?:\[(?P<unit>[^\]]*)\])?\s*:\s*(?P<text>.*)$")


@dataclass(frozen=True)
class Parameter:
    """One settable value of a case (``--set name=VALUE`` or ``Simulation(case, name=VALUE)``)."""

    name: str
    group: str  # "scene", "run" or "solver"
    type: str  # e.g. "float", "int", "bool", "str", "float or None", "3 floats"
    default: typing.Any  # the case's default
    unit: str  # SI unit, "" when dimensionless or not a quantity
    allowed: str  # the enforced range or choices, e.g. "(0, 0.025]", "'on', 'off'"; "" when not checked at the default
    doc: str  # the docstring entry, whole
    case_default: bool = False  # the case sets this default (it differs from the dataclass's own)

    @property
    def summary(self) -> str:
        """The first sentence of the meaning."""
        text = " ".join(self.doc.split())
        m = re.search(r"\.\s+(?=[A-Z])", text)  # "eq. 2" does not end a sentence
        return text[: m.start() + 1] if m else text


def attribute_docs(cls) -> dict:
    """{field: (unit, text)} from the ``Attributes:`` sections of ``cls`` and its bases (the
    subclass's entry wins)."""
    out = {}
    for klass in reversed(cls.__mro__):
        out.update(_parse_attributes(klass.__dict__.get("__doc__") or ""))
    return out


def _parse_attributes(doc: str) -> dict:
    lines = doc.expandtabs().splitlines()
    out, name, indent, inside = {}, None, None, False
    for line in lines:
        stripped = line.strip()
        if stripped == "Attributes:":
            inside, name, indent = True, None, None
            continue
        if not inside:
            continue
        if not stripped:
            continue
        lead = len(line) - len(line.lstrip())
        if indent is None:
            indent = lead
        if lead < indent:  # the section ended
            inside, name = False, None
            continue
        m = _ENTRY.match(stripped) if lead == indent else None
        if m:
            name = m.group("name")
            out[name] = [(m.group("unit") or "").strip(), m.group("text").strip()]
        elif name is not None:
            out[name][1] += " " + stripped
    return {k: (u, t) for k, (u, t) in out.items()}


def allowed_text(checks) -> str:
    """The recorded checks of one parameter as one text: numeric ranges intersected (a
    parameter checked twice, e.g. by a base class and by its scene, shows the tighter bounds)."""
    ranges = [c[1:] for c in checks if c[0] == "range"]
    choices = [c[1] for c in checks if c[0] == "choice"]
    parts = ["None"] if any(c[0] == "none" for c in checks) else []
    if ranges:
        lo, hi, lo_open, hi_open = None, None, False, False
        for a, b, ao, bo in ranges:
            if a is not None and (lo is None or a > lo or (a == lo and ao)):
                lo, lo_open = a, ao
            if b is not None and (hi is None or b < hi or (b == hi and bo)):
                hi, hi_open = b, bo
        parts.append(range_text(lo, hi, lo_open, hi_open))
    for ch in dict.fromkeys(choices):
        parts.append(", ".join(map(repr, ch)))
    if parts[:1] == ["None"] and len(parts) > 1:  # "None or [0, inf)"
        return "None or " + "; ".join(parts[1:])
    return "; ".join(parts)


def _type_name(ann) -> str:
    if isinstance(ann, str):
        ann = eval(ann, vars(typing))  # noqa: S307  (annotations of the dataclasses themselves)
    args = typing.get_args(ann)
    if type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return " or ".join(_type_name(a) for a in rest) + " or None"
    if ann is tuple or typing.get_origin(ann) is tuple:
        return "3 floats"
    return getattr(ann, "__name__", str(ann))


def _group(cls, instance, group, changed, checks) -> list:
    docs = attribute_docs(cls)
    types = field_types(cls)
    plain = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            plain[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            plain[f.name] = f.default_factory()
    rows = []
    for f in dataclasses.fields(cls):
        unit, text = docs.get(f.name, ("", ""))
        value = getattr(instance, f.name)
        rows.append(Parameter(f.name, group, _type_name(types[f.name]), value, unit, allowed_text(checks.get(f.name, [])), text,
                              case_default=f.name in changed or plain.get(f.name, object()) != value))
    return rows


def parameters(case) -> list:
    """Every parameter of a case (a name, a scene file or a Scene), scene parameters first, then
    run and solver settings, as :class:`Parameter` rows with the case's defaults."""
    from .scenes import make_case, resolve_scene

    scene = resolve_scene(case)
    with recording_checks() as checks:
        c = make_case(scene)
        scene.Params(**{f.name: getattr(c.scene, f.name) for f in dataclasses.fields(c.scene)})  # record at the case's values
        RunConfig(**dataclasses.asdict(c.run))
        SolverConfig(**dataclasses.asdict(c.solver))
    changed_solver = set(scene.solver_defaults or {}) | set(scene.solver_defaults_for(c.scene)) | {"sound_speed"}
    return (_group(type(c.scene), c.scene, "scene", set(scene.param_defaults or {}), checks)
            + _group(RunConfig, c.run, "run", set(scene.run_defaults or {}), checks)
            + _group(SolverConfig, c.solver, "solver", changed_solver, checks))


def _value_text(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, tuple):
        return ",".join(_value_text(x) for x in v)
    if isinstance(v, str):
        return v
    return repr(v)


def format_parameters(case) -> str:
    """The table that ``warpmps cases CASE`` prints."""
    from .scenes import resolve_scene

    scene = resolve_scene(case)
    rows = parameters(scene)
    titles = {"scene": "Scene parameters", "run": "Run settings", "solver": "Solver settings (* the case's own default)"}
    out = [f"{scene.name}: {scene.description}".rstrip(": "), "",
           "Set any of these with --set KEY=VALUE (warpmps run), or as keywords: warpmps.Simulation(case, KEY=VALUE).", ""]
    head = ("name", "type", "default", "unit", "allowed", "meaning")
    for group in ("scene", "run", "solver"):
        table = [(("*" if group == "solver" and r.case_default else "") + r.name, r.type, _value_text(r.default), r.unit or "-",
                  r.allowed or "-", r.summary) for r in rows if r.group == group]
        widths = [max(len(head[i]), *(len(t[i]) for t in table)) for i in range(5)]
        out.append(titles[group] + ":")
        out.append("  " + "  ".join(h.ljust(w) for h, w in zip(head[:5], widths)) + "  " + head[5])
        for t in table:
            out.append("  " + "  ".join(v.ljust(w) for v, w in zip(t[:5], widths)) + "  " + t[5])
        out.append("")
    return "\n".join(out).rstrip() + "\n"
