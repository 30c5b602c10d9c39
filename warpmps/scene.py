"""Scenes: the public way to describe a simulation, used by the built-in cases and by users alike.

A scene is a subclass of :class:`Scene` with a frozen, validated parameter dataclass and a
``build`` method that adds geometry, bodies, emitters and diagnostics to a
:class:`warpmps.SceneBuilder`::

    from dataclasses import dataclass
    import warpmps
    from warpmps.config import check_range

    @dataclass(frozen=True)
    class PoolParams:
        '''Still water in a box.

        Attributes:
            d0 [m]: particle diameter. Every scene's Params has d0.
            depth [m]: still-water depth.
        '''

        d0: float = 0.02
        depth: float = 0.2

        def __post_init__(self):
            check_range("depth", self.depth, 4 * self.d0, None)

    class Pool(warpmps.Scene):
        name = "pool"
        description = "still water in a box"
        Params = PoolParams
        run_defaults = {"duration": 0.5, "output_interval": 0.01}

        def reference_speed(self, p, solver):
            return (2 * 9.81 * p.depth) ** 0.5       # m/s; the default sound speed is 10x this

        def build(self, b, p, solver):
            b.add_fluid_block((0, 0, 0), (0.2, 0.2, p.depth))
            b.add_tank((0, 0, 0), (0.2, 0.2, p.depth + 4 * p.d0))
            b.add_diagnostic(warpmps.diagnostics.WaterLevel("level", [(0.1, 0.1, 0.0)], 0.05, 1.0))

    sim = warpmps.Simulation(Pool(), device="cpu", depth=0.1)   # any parameter by key
    warpmps.register_case("pool", Pool())                         # or: listed by `warpmps cases`

A scene in its own file runs from the command line (``warpmps run my_scene.py --set depth=0.1``):
the file defines one Scene subclass (or ``SCENE = MyScene()``). :func:`load_scene_file` loads it
and remembers its text and SHA-256 hash, which the run file stores, so ``--restart`` and
``export-usd`` work without the file and refuse a file changed since (unless told which to use).
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import os
import sys
import types

from .config import ConfigError



def _not_a_stem(name: str) -> bool:
    """Whether ``name`` cannot be a file name in the output folder: a separator, NUL, a leading dot
    (".", "..", hidden files) or blank."""
    seps = {"/", "\\", os.sep} | ({os.altsep} if os.altsep else set())
    return not name.strip() or name.startswith(".") or "\0" in name or any(c in name for c in seps)


class Scene:
    """Base class of every scene (built-in or the user's). Subclasses set:

    Attributes:
        name: the case name (``warpmps run NAME``, the run file's ``case``).
        description: one line for ``warpmps cases``.
        Params: a frozen dataclass of the scene's parameters (SI units), validated in its
            ``__post_init__``; it must have a ``d0`` field (particle diameter, m).
        param_defaults: Params values that differ from the dataclass's defaults (variants of one
            scene, e.g. ``bridge_small``).
        solver_defaults: :class:`warpmps.SolverConfig` values that differ from its defaults.
        run_defaults: ``duration`` (s) and ``output_interval`` (s).

    and implement :meth:`build` (and :meth:`reference_speed`, or give ``sound_speed``).
    """

    name: str = ""
    description: str = ""
    Params: type = None
    param_defaults: dict = {}
    solver_defaults: dict = {}
    run_defaults: dict = {}

    # set by load_scene_file for scenes read from a file
    source: str | None = None
    source_sha256: str | None = None
    source_path: str | None = None

    def solver_defaults_for(self, params) -> dict:
        """Solver values that follow the scene's parameters (e.g. gravity tilted by a slope),
        applied unless the user gives them."""
        return {}

    def reference_speed(self, params, solver) -> float:
        """The flow's speed scale (m/s): the default sound speed is 10 times it."""
        raise ConfigError(f"scene {self.name!r} defines no reference_speed: give sound_speed (m/s)")

    def build(self, builder, params, solver) -> None:
        """Add particles, solids, bodies, emitters and diagnostics to ``builder`` (a
        :class:`warpmps.SceneBuilder` of spacing ``params.d0`` on the run's device)."""
        raise NotImplementedError(f"scene {self.name!r} must implement build(builder, params, solver)")

    def check(self):
        """Refuse an incomplete scene class with a message naming what is missing."""
        label = self.name or type(self).__name__
        if not self.name or not isinstance(self.name, str):
            raise ConfigError(f"scene {type(self).__name__}: set name = '...' (the case name)")
        if self.Params is None or not dataclasses.is_dataclass(self.Params):
            raise ConfigError(f"scene {label!r}: Params must be a frozen dataclass of the scene's parameters")
        if "d0" not in {f.name for f in dataclasses.fields(self.Params)}:
            raise ConfigError(f"scene {label!r}: its Params must have a d0 field (particle diameter, m)")
        if not self.Params.__dataclass_params__.frozen:
            raise ConfigError(f"scene {label!r}: Params must be frozen (@dataclass(frozen=True))")
        if type(self).build is Scene.build:
            raise ConfigError(f"scene {label!r} must implement build(builder, params, solver)")
        if _not_a_stem(self.name):  # it names the run's files: CASE.h5, CASE.usdc
            raise ConfigError(f"scene {label!r}: name = {self.name!r} names the output files, so it must be a file name without a folder "
                              "(no / or \\, not starting with .)")
        from .config import RunConfig, SolverConfig, field_types

        taken = {"SolverConfig": field_types(SolverConfig), "RunConfig": field_types(RunConfig)}
        for f in dataclasses.fields(self.Params):
            for cls, keys in taken.items():
                if f.name in keys:  # a key reaches one group only: the setting would never be set
                    raise ConfigError(f"scene {label!r}: its Params field {f.name!r} has the name of a {cls} setting; rename it "
                                      "(scene parameters, solver and run settings share one set of keys)")
        for attr, keys in (("param_defaults", field_types(self.Params)), ("solver_defaults", taken["SolverConfig"]),
                           ("run_defaults", taken["RunConfig"])):
            given = getattr(self, attr)
            given = {} if given is None else given  # make_case reads None as no defaults
            if not isinstance(given, dict):
                raise ConfigError(f"scene {label!r}: {attr} = {given!r} must be a dict of settings by name")
            unknown = sorted(k for k in given if k not in keys)
            if unknown:
                raise ConfigError(f"scene {label!r}: {attr} has {', '.join(map(repr, unknown))}, not a field of "
                                  f"{'its Params' if attr == 'param_defaults' else attr.split('_')[0].capitalize() + 'Config'}; "
                                  f"allowed: {', '.join(sorted(keys))}")
        return self


def as_scene(obj) -> Scene:
    """A Scene instance from an instance or a subclass."""
    if isinstance(obj, type) and issubclass(obj, Scene):
        obj = obj()
    if not isinstance(obj, Scene):
        raise ConfigError(f"scene = {obj!r}: give a warpmps.Scene (an instance or a subclass), a case name or a scene file (.py)")
    return obj.check()


def register_case(name, scene, description=None, replace=False):
    """Add ``scene`` (a Scene instance or subclass) to the built-in cases as ``name``: it is listed
    by ``warpmps cases``, runs as ``Simulation(name)`` and ``warpmps run name`` (in this process),
    and restarts by name. ``replace=True`` replaces a case of that name."""
    from . import scenes

    sc = as_scene(scene)
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"name = {name!r}: a case name is a Python identifier (letters, digits, _)")
    if description is not None and not isinstance(description, str):
        raise ConfigError(f"description = {description!r} must be text (one line for `warpmps cases`) or None")
    if name in scenes.CASES and not replace and scenes.CASES[name] is not sc:
        raise ConfigError(f"case {name!r} exists already: pass replace=True to replace it")
    if sc.name != name or description is not None:
        sc = _renamed(sc, name, description)
    scenes.CASES[name] = sc
    return sc


def _renamed(sc, name, description):
    clone = object.__new__(type(sc))
    clone.__dict__.update(sc.__dict__)
    clone.name = name
    if description is not None:
        clone.description = description
    return clone


def unregister_case(name):
    """Remove a case added with register_case (the built-in cases cannot be removed)."""
    from . import scenes

    if name in scenes.BUILTIN:
        raise ConfigError(f"case {name!r} is built in and cannot be removed")
    scenes.CASES.pop(name, None)


# ---------------------------------------------------------------------------------- scene files

def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def scene_from_source(source: str, path: str = "<scene>", sha256: str | None = None) -> Scene:
    """The Scene defined by Python ``source`` (the text of a scene file): its ``SCENE`` object, or
    its one Scene subclass. ``path`` names it in messages and tracebacks."""
    digest = sha256 or sha256_text(source)
    mod_name = f"warpmps_scene_{digest[:16]}"
    mod = sys.modules.get(mod_name)
    if mod is None or getattr(mod, "__warpmps_sha256__", None) != digest:
        mod = types.ModuleType(mod_name)
        mod.__file__ = os.path.abspath(path) if not path.startswith("<") else path
        mod.__warpmps_sha256__ = digest
        sys.modules[mod_name] = mod  # dataclasses and pickling look the module up by name
        try:
            exec(compile(source, mod.__file__, "exec"), mod.__dict__)  # noqa: S102  (the user's own scene file)
        except SyntaxError as e:
            sys.modules.pop(mod_name, None)
            if e.filename == mod.__file__:
                raise ConfigError(f"scene file {path}: {type(e).__name__} at line {e.lineno}: {e.msg}") from e
            raise ConfigError(f"scene file {path} failed while loading: {type(e).__name__} in {e.filename}, line {e.lineno}: "
                              f"{e.msg}") from e
        except ConfigError:
            sys.modules.pop(mod_name, None)
            raise
        except Exception as e:  # its imports or top-level code failed: say where, keep the traceback chained
            sys.modules.pop(mod_name, None)
            tb = e.__traceback__
            line = None
            while tb is not None:
                if tb.tb_frame.f_code.co_filename == mod.__file__:
                    line = tb.tb_lineno
                tb = tb.tb_next
            where = f" at line {line}" if line is not None else ""
            raise ConfigError(f"scene file {path} failed while loading{where}: {type(e).__name__}: {e}") from e
    if isinstance(getattr(mod, "SCENE", None), (Scene, type)):
        scene = as_scene(mod.SCENE)
    else:
        found = [v for v in vars(mod).values() if isinstance(v, type) and issubclass(v, Scene) and v.__module__ == mod_name]
        if len(found) != 1:
            names = ", ".join(c.__name__ for c in found) or "none"
            raise ConfigError(f"scene file {path}: define exactly one warpmps.Scene subclass, or SCENE = YourScene() "
                              f"(found {len(found)}: {names})")
        scene = as_scene(found[0])
    scene.source, scene.source_sha256, scene.source_path = source, digest, os.path.abspath(path) if not path.startswith("<") else path
    return scene


def load_scene_file(path) -> Scene:
    """The Scene defined in the Python file ``path`` (see the module docstring)."""
    path = os.fspath(path)
    if not path.endswith(".py"):
        raise ConfigError(f"scene file {path!r}: a scene file is a Python file ending in .py")
    if not os.path.isfile(path):
        raise ConfigError(f"scene file {path!r} does not exist")
    try:
        with open(path, encoding="utf-8") as f:
            source = f.read()
    except UnicodeDecodeError as e:
        raise ConfigError(f"scene file {path!r} is not UTF-8 text (byte {e.start}): save it as UTF-8") from None
    except OSError as e:
        raise ConfigError(f"scene file {path!r} cannot be read: {e.strerror or e}") from None
    return scene_from_source(source, path)


def scene_source_of(scene: Scene):
    """(source text, sha256, path) of a scene not built into warpmps, for the run file: the text of
    the file it was loaded from, or of the module that defines its class; None for built-in
    scenes or where the source cannot be found (a class typed into an interpreter)."""
    if scene.source is not None:
        return scene.source, scene.source_sha256, scene.source_path
    mod = inspect.getmodule(type(scene))
    if mod is None or mod.__name__.startswith("warpmps.") or not getattr(mod, "__file__", None):
        return None
    try:
        with open(mod.__file__, encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return None
    return text, sha256_text(text), os.path.abspath(mod.__file__)


def scene_from_run_file(attrs, name, changed_scene=None) -> Scene | None:
    """The scene a run file was made with, from its stored source (root attributes
    ``scene_source``, ``scene_sha256``, ``scene_path``), or None if it stores none.

    When the file at ``scene_path`` still exists and its text has changed since the run, this
    refuses unless ``changed_scene`` says which to use: ``"stored"`` (the source in the run file)
    or ``"file"`` (the edited file)."""
    if changed_scene not in (None, "stored", "file"):
        raise ConfigError(f"changed_scene = {changed_scene!r}: allowed 'stored' or 'file'")
    if "scene_source" not in attrs:
        if changed_scene is not None:  # used to be ignored without a word
            raise ConfigError(f"changed_scene = {changed_scene!r}: the run is of the built-in case {name!r}, which stores no scene "
                              "source to choose from; leave it out")
        return None
    source = str(attrs["scene_source"])
    digest = str(attrs["scene_sha256"])
    path = str(attrs.get("scene_path", "<scene>"))
    if sha256_text(source) != digest:
        raise ConfigError(f"the run file's stored scene source does not match its hash {digest[:12]}...: the file is damaged")
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as f:
            now = f.read()
        if sha256_text(now) != digest:
            if changed_scene is None:
                raise ConfigError(f"scene file {path} has changed since the run (sha256 {sha256_text(now)[:12]}... now, "
                                  f"{digest[:12]}... in the run file): pass --changed-scene stored to continue with the "
                                  "source stored in the run file, or --changed-scene file to use the edited file")
            if changed_scene == "file":
                return scene_from_source(now, path)
    scene = scene_from_source(source, path, digest)
    if scene.name != name:
        scene = _renamed(scene, name, None)
    return scene
