"""USD export: time-sampled particle points and body transforms that play in usdview, Blender and
Omniverse. ``pxr`` (usd-core) is imported only here.

Layout of ``CASE.usdc`` (the stage a viewer opens):

- stage metadata: ``metersPerUnit = 1``, ``upAxis = Z``, ``timeCodesPerSecond`` =
  ``framesPerSecond`` = the frame rate, start and end time codes (integer frames);
- ``/World/Boundary/<part>``: the wall particles as one ``UsdGeom.Points`` per named part of the
  boundary (a tank's ``floor``, ``wall_x_min``, ``wall_x_max``, ``wall_y_min``, ``wall_y_max``;
  the bridge's ``bed``, ``wall_y_min``, ``wall_y_max``, ``deck``, ``weir``, ``piers``; a solid's
  name; ``walls`` for the rest), so a viewer can hide the wall nearest the camera
  (``wall_y_min`` faces a camera at y < 0). Written once, in ``CASE.usd_frames/static.usdc``, a
  sublayer;
- ``/World/Water``: ``UsdGeom.Points`` with time-sampled ``points`` (m), ``ids``, ``widths``
  (particle diameters, m), ``velocities`` (m/s), one primvar per chosen field (``pressure`` in
  Pa, ``number_density``) and ``displayColor`` (per particle, from the colour field);
- ``/World/Bodies/<name>``: one ``Points`` prim per log, named after it, holding the body's rest
  shape, with time-sampled ``xformOp:translate`` (centre of mass, m), ``xformOp:orient`` (unit
  quaternion) and ``xformOp:scale``: 1 while the log is in the run, 0 before its release and
  after it left (viewers that ignore the ``visibility`` samples, Blender's importer among them,
  then show nothing of it), and ``visibility``;
- ``/World/Looks/{Water,Boundary,Log}``: ``UsdPreviewSurface`` materials bound to those prims;
  the water's ``diffuseColor`` reads the ``displayColor`` primvar.

**Stable order.** Each frame's water points are sorted by particle id, so a viewer interpolating
between two frames (sub-frame playback, motion blur) blends each particle with itself. Where the
set of ids changes between two frames (inflow, outflow, escapes), the second frame gets a
different array length (one zero-width point, id -1, appended when the counts would be equal):
USD does not interpolate arrays of different lengths, so it holds the earlier frame there
instead of pairing different particles.

**Colour.** ``color = "speed"`` (m/s, default), ``"pressure"`` (Pa) or ``"none"`` (one blue).
The field maps linearly onto ``color_range`` (default: ``[0, 2 sqrt(g H)]`` m/s for speed and
``[0, rho g H]`` Pa for pressure, H the initial water column's height), clipped at both ends,
through the colour map :data:`COLOR_MAP` (dark blue, blue, light blue, yellow, red at 0, 1/4,
1/2, 3/4, 1). The field, range and unit are in the stage's ``customLayerData``
(``warpmps_color``).

Long runs: every frame is its own small layer ``CASE.usd_frames/frame_NNNNNN.usdc``, stitched into
the stage as USD value clips, and ``CASE.usdc`` is rewritten (atomically: written beside, then
renamed) after each frame, so memory does not grow with the run and a killed run leaves a stage
holding every whole frame written so far. ``snapshot`` copies a frame off the device and
``write_arrays`` writes it, so the CLI writes frames on a background thread while the run goes on. The particle count may change between frames: ``ids``
and ``widths`` are written with every sample. The stage's ``customLayerData`` holds the run id
(``warpmps_run_id``) when one is given.

Every file is written beside its target (``.tmp_*``) and renamed, so a failed write (a full disk)
leaves no half-written file: it raises an ``OSError`` (:class:`warpmps.io.hdf5.OutputWriteError`,
with the errno, also for pxr's ``Tf.ErrorException``) naming the file, and the stage keeps the
frames written before.
"""

from __future__ import annotations

import math
import os
import traceback

import numpy as np

from ..model import KIND_NAMES
from .hdf5 import remove_quietly, write_error


def _pxr():
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt  # noqa: F401

    return Gf, Sdf, Usd, UsdGeom, Vt


FIELDS = {"pressure": ("particle_p", "Pa"), "number_density": ("particle_n", "1")}
RUN_ID_KEY = "warpmps_run_id"  # the stage's customLayerData key of the run id
COLOR_KEY = "warpmps_color"  # the stage's customLayerData key of the colour field, range and map
COLOR_FIELDS = {"speed": "m/s", "pressure": "Pa", "none": ""}
COLOR_MAP = ((0.0, (0.03, 0.10, 0.40)), (0.25, (0.08, 0.35, 0.80)), (0.5, (0.35, 0.75, 0.95)), (0.75, (0.98, 0.85, 0.30)),
             (1.0, (0.85, 0.15, 0.08)))
"""(position in [0, 1], linear RGB): the water's colour map, piecewise linear between the stops."""
WATER_RGB, BOUNDARY_RGB, LOG_RGB = (0.2, 0.45, 0.9), (0.55, 0.55, 0.55), (0.55, 0.35, 0.2)
PAD_ID = -1  # the id of the zero-width point that marks a change of the particle set (see the module's documentation)


def color_of(values, lo, hi):
    """RGB [N, 3] float32 of ``values`` mapped linearly from [lo, hi] onto :data:`COLOR_MAP`
    (clipped at both ends; a non-finite value gets the top colour)."""
    v = np.asarray(values, np.float64)
    s = np.clip((v - lo) / (hi - lo), 0.0, 1.0)
    s = np.where(np.isfinite(s), s, 1.0)
    stops = np.array([c[0] for c in COLOR_MAP])
    rgb = np.array([c[1] for c in COLOR_MAP])
    return np.stack([np.interp(s, stops, rgb[:, k]) for k in range(3)], axis=-1).astype(np.float32)


def default_color_range(color, water_z, g=9.81, rho=1000.0):
    """The colour range of ``color`` for water whose heights (m) at the start are ``water_z``:
    H = their spread (1 m without water); speed [0, 2 sqrt(g H)] m/s, pressure [0, rho g H] Pa."""
    z = np.asarray(water_z, np.float64)
    h = float(z.max() - z.min()) if z.size > 1 else 1.0
    h = h if h > 0 else 1.0
    if color == "speed":
        return (0.0, 2.0 * float(np.sqrt(g * h)))
    if color == "pressure":
        return (0.0, rho * g * h)
    return None


def _saved(ok, path):
    """pxr's Save and Export return False (without raising) on some failures."""
    if not ok:
        raise OSError(f"USD could not save {path}")


def stage_run_id(path):
    """The run id stored in the stage ``path`` (customLayerData ``warpmps_run_id``), or None."""
    _, Sdf, _, _, _ = _pxr()
    layer = Sdf.Layer.OpenAsAnonymous(os.fspath(path))
    rid = None if layer is None else layer.customLayerData.get(RUN_ID_KEY)
    return None if rid is None else str(rid)


def check_options(kinds, fields, kinds_label="kinds", fields_label="fields", color="none", color_range=None, color_label="color"):
    """Refuse particle kinds, per-particle fields or a colour option that cannot be exported
    (ConfigError naming the option and the allowed values)."""
    from ..config import ConfigError

    if color not in COLOR_FIELDS:
        raise ConfigError(f"{color_label} = {color!r}: allowed {', '.join(COLOR_FIELDS)}")
    if color_range is not None:
        try:
            lo, hi = (float(v) for v in color_range)
        except (TypeError, ValueError):
            raise ConfigError(f"{color_label}_range = {color_range!r}: give two numbers (lo, hi) in the field's unit") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ConfigError(f"{color_label}_range = {color_range!r}: allowed finite lo < hi")

    if not len(kinds):
        raise ConfigError(f"{kinds_label} names no particle kind: give one or more of {', '.join(KIND_NAMES)} (the kinds shown as water points)")
    for k in kinds:
        if k not in KIND_NAMES:
            raise ConfigError(f"{kinds_label}: {k!r} is not a particle kind; allowed: {', '.join(KIND_NAMES)}")
    for fld in fields:
        if fld not in FIELDS:
            raise ConfigError(f"{fields_label}: {fld!r} is not exportable; allowed: {', '.join(FIELDS)} or none")


def stage_color(path):
    """The colour settings stored in the stage ``path``: {"field", "unit", "range" (lo, hi), "map"}
    ({} when the water is not coloured by a field)."""
    _, Sdf, _, _, _ = _pxr()
    layer = Sdf.Layer.OpenAsAnonymous(os.fspath(path))
    data = {} if layer is None else dict(layer.customLayerData.get(COLOR_KEY) or {})
    if "range" in data:
        r = data["range"][0]
        data["range"] = (float(r[0]), float(r[1]))
    return data


def part_names_of(ids, particle_part, part_names):
    """Each boundary particle's part name from its id: ``particle_part[id]`` indexes
    ``part_names``; a particle without a part (or a scene without parts) is in ``walls``."""
    ids = np.asarray(ids, np.int64)
    out = np.full(len(ids), "walls", dtype=object)
    if particle_part is None or not part_names:
        return out
    codes = np.asarray(particle_part)
    known = ids < len(codes)
    c = np.full(len(ids), -1, np.int64)
    c[known] = codes[ids[known]]
    names = np.asarray(list(part_names), dtype=object)
    out[c >= 0] = names[c[c >= 0]]
    return out


def bodies_present(rigid_x, body_position, radii):
    """Whether each body is in the run at a frame, from the frame's rigid particles ``rigid_x``
    [N, 3] (m): some particle lies within ``radii[k]`` (m) of body k's centre ``body_position[k]``."""
    bp = np.asarray(body_position, np.float64).reshape(-1, 3)
    x = np.asarray(rigid_x, np.float64).reshape(-1, 3)
    out = np.zeros(len(bp), bool)
    for k in range(len(bp)):
        out[k] = bool(len(x)) and bool(np.any(np.sum((x - bp[k]) ** 2, axis=1) <= float(radii[k]) ** 2))
    return out


def Sdf_valid_name(name):
    _, Sdf, _, _, _ = _pxr()
    return Sdf.Path.IsValidIdentifier(str(name))


def _material(st, path, rgb, primvar=False):
    """A UsdPreviewSurface material at ``path`` of colour ``rgb``; ``primvar``: its diffuseColor
    reads the prim's ``displayColor`` (``rgb`` where the primvar is absent)."""
    from pxr import Gf, Sdf, UsdShade

    mat = UsdShade.Material.Define(st, path)
    surf = UsdShade.Shader.Define(st, f"{path}/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.35 if primvar or path.endswith("Water") else 0.8)
    surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    color = surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if primvar:
        reader = UsdShade.Shader.Define(st, f"{path}/DisplayColor")
        reader.CreateIdAttr("UsdPrimvarReader_float3")
        reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("displayColor")
        reader.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(*rgb))
        color.ConnectToSource(reader.ConnectableAPI(), "result", UsdShade.AttributeType.Output, Sdf.ValueTypeNames.Float3)
    else:
        color.Set(Gf.Vec3f(*rgb))
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    return mat


def _frame_layout(path, frame):
    """(sorted ids without the pad point, array length) of the frame layer ``path``."""
    _, _, Usd, UsdGeom, _ = _pxr()
    st = Usd.Stage.Open(os.fspath(path))
    ids = np.asarray(UsdGeom.Points(st.GetPrimAtPath("/World/Water")).GetIdsAttr().Get(Usd.TimeCode(frame)) or [], np.int64)
    return ids[ids != PAD_ID], len(ids)


def frame_number(t, fps):
    """The stage's time code (frame number) of model time t (s) at fps frames per second."""
    return int(round(t * fps))


class UsdWriter:
    """Writes one frame at a time. Args: path (``.usdc`` or ``.usda``), fps (frames per second),
    kinds (particle kinds shown as water points), fields (primvars: ``pressure``,
    ``number_density``), run_id (a string stored in the stage's customLayerData as
    ``warpmps_run_id``; None: none), color (the water's colour field: ``speed``, ``pressure`` or
    ``none``), color_range ((lo, hi) in the field's unit; None: from the water at the start, see
    :func:`default_color_range`, or of the first frame written)."""

    def __init__(self, path, fps, kinds=("fluid",), fields=("pressure",), run_id=None, color="speed", color_range=None):
        if not (isinstance(fps, (int, float)) and fps > 0):
            raise ValueError(f"fps = {fps!r} must be > 0")
        check_options(kinds, fields, color=color, color_range=color_range)
        self.path = os.fspath(path)
        self.fps = float(fps)
        self.kinds = tuple(kinds)
        self.fields = tuple(fields)
        self.color = color
        self.color_range = None if color_range is None else tuple(float(v) for v in color_range)
        stem, _ = os.path.splitext(self.path)
        self.dir = stem + ".usd_frames"
        self.frames = []  # frame numbers written
        self.body_names = []
        self.run_id = None if run_id is None else str(run_id)
        self._layout = None  # (sorted ids, array length) of the last frame written

    def _commit(self, write, tmp, final, note=None):
        """write(tmp) writes a file through pxr, then tmp is renamed over final. A failure removes tmp
        and raises an OSError naming final (pxr's Tf.ErrorException included)."""
        try:
            write(tmp)
            os.replace(tmp, final)
        except (OSError, RuntimeError) as e:  # Tf.ErrorException is a RuntimeError
            traceback.clear_frames(e.__traceback__)  # the failed write's layers go now, not with the exception
            remove_quietly(tmp)
            raise write_error(e, final, note) from e

    def _kept(self):
        n = len(self.frames)
        return f"the stage keeps the {n} frame{'' if n == 1 else 's'} written before" if n else None

    # ------------------------------------------------------------------ from a Simulation
    def frame_of(self, t):
        return frame_number(t, self.fps)

    def begin(self, sim):
        """Write the static layer (boundaries in named parts, body shapes) and the manifest."""
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        x = sim.state.particle_x.numpy()[:n]
        d = sim.model.particle_diameter.numpy()[:n]
        wall = kind == KIND_NAMES["wall"]
        bodies = []
        if sim.model.body_count:
            rest = sim.model.particle_rest.numpy()[:n]
            body = sim.model.particle_body.numpy()[:n]
            shapes = getattr(sim, "body_shapes", None)
            for k, name in enumerate(sim.body_names):
                if shapes is not None:  # bodies released later (log feeder) have no particle yet
                    bodies.append((name, shapes[k][0], shapes[k][1]))
                else:
                    sel = body == k
                    bodies.append((name, rest[sel], d[sel]))
        ids = sim.model.particle_id.numpy()[:n]
        part = part_names_of(ids[wall], getattr(sim, "particle_part", None), getattr(sim, "part_names", None))
        if self.color != "none" and self.color_range is None:
            water = np.isin(kind, [KIND_NAMES[k] for k in self.kinds])
            self.color_range = default_color_range(self.color, x[water][:, 2], float(np.linalg.norm(sim.model.solver_config.gravity)),
                                                   float(sim.model.solver_config.rho0))
        self.begin_arrays(x[wall], d[wall], bodies, slope_angle=float(sim.attrs.get("slope_angle", 0.0)), boundary_part=part)

    def snapshot(self, sim):
        """Copy what a frame needs from the device (the only part that must wait for the GPU);
        returns the arguments of :meth:`write_arrays`."""
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        sel = np.isin(kind, [KIND_NAMES[k] for k in self.kinds])
        want = set(self.fields) | ({"pressure"} if self.color == "pressure" else set())
        fields = {f: getattr(sim.state, FIELDS[f][0]).numpy()[:n][sel] for f in FIELDS if f in want}
        bs = sim.body_state() if sim.model.body_count else None
        visible = None
        if bs is not None:  # a body with no particle (not yet released, or gone through the outflow) is hidden
            body = sim.model.particle_body.numpy()[:n]
            visible = np.bincount(body[body >= 0], minlength=sim.model.body_count)[: sim.model.body_count] > 0
        return (self.frame_of(sim.time), sim.state.particle_x.numpy()[:n][sel], sim.model.particle_id.numpy()[:n][sel],
                sim.model.particle_diameter.numpy()[:n][sel], sim.state.particle_v.numpy()[:n][sel], fields,
                None if bs is None else bs["position"], None if bs is None else bs["orientation"], visible)

    def write(self, sim):
        """Write the current state as the frame at the simulation's time."""
        self.write_arrays(*self.snapshot(sim))

    def resume(self, sim):
        """Continue a stage after a restart: keep the frames at or before the simulation's time
        (those after it are written again) and the stage's colour field and range."""
        import glob

        self.body_names = list(sim.body_names) if sim.model.body_count else []
        if os.path.exists(self.path):  # the restarted run keeps its id, and its stage's colour field and range
            try:
                self.run_id = stage_run_id(self.path) if self.run_id is None else self.run_id
                stored = stage_color(self.path)
                self.color = stored.get("field", "none")  # the static layer was written for it (a stage from before colours: none)
                self.color_range = stored.get("range")
            except Exception:
                pass
        if not os.path.exists(os.path.join(self.dir, "static.usdc")):
            self.begin(sim)
        now = math.floor(sim.time * self.fps + 1e-6)  # the last frame at or before the restart (one after it is written again)
        kept = []
        for name in sorted(glob.glob(os.path.join(self.dir, "frame_*.usdc"))):
            f = int(os.path.basename(name)[6:12])
            if f <= now:
                kept.append(f)
            else:
                os.remove(name)
        self.frames = kept
        if not kept:
            self.write(sim)
        else:
            last = os.path.join(self.dir, f"frame_{kept[-1]:06d}.usdc")
            self._layout = _frame_layout(last, kept[-1])
            self._write_manifest(last)
            self._write_stage()

    # ------------------------------------------------------------------ from arrays
    def begin_arrays(self, boundary_x, boundary_d, bodies, slope_angle=0.0, boundary_part=None):
        """bodies: [(name, rest offsets [N, 3], diameters [N])]. slope_angle (rad): a scene in a
        channel frame (x along a bed sloping down by this angle) is shown rotated back to the
        world by a rotation about y on /World. boundary_part: each boundary particle's part name
        (None: all ``walls``)."""
        try:
            os.makedirs(self.dir, exist_ok=True)
        except OSError as e:
            raise write_error(e, self.dir) from e
        self.body_names = [b[0] for b in bodies]
        bad = [b for b in self.body_names if not Sdf_valid_name(b)]
        if bad:
            raise ValueError(f"body name {bad[0]!r} is not a valid USD prim name (letters, digits and _, not starting with a digit)")
        part = np.full(len(boundary_x), "walls", dtype=object) if boundary_part is None else np.asarray(boundary_part, dtype=object)
        self._commit(lambda tmp: self._static_layer(tmp, boundary_x, boundary_d, part, bodies, slope_angle), os.path.join(self.dir, ".tmp_static.usdc"),
                     os.path.join(self.dir, "static.usdc"))

    def _static_layer(self, path, boundary_x, boundary_d, boundary_part, bodies, slope_angle):
        Gf, Sdf, Usd, UsdGeom, Vt = _pxr()
        from pxr import UsdShade

        st = Usd.Stage.CreateNew(path)
        world = UsdGeom.Xform.Define(st, "/World")
        if slope_angle:
            world.AddRotateYOp().Set(float(np.degrees(slope_angle)))
        looks = {name: _material(st, f"/World/Looks/{name}", rgb, primvar=(name == "Water" and self.color != "none"))
                 for name, rgb in (("Water", WATER_RGB), ("Boundary", BOUNDARY_RGB), ("Log", LOG_RGB))}

        def points(path, x, d, rgb, look):
            pts = UsdGeom.Points.Define(st, path)
            pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(x, np.float32)))
            pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.asarray(d, np.float32)))
            pts.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*rgb)]))
            UsdShade.MaterialBindingAPI.Apply(pts.GetPrim()).Bind(looks[look])
            return pts

        UsdGeom.Xform.Define(st, "/World/Boundary")
        for name in dict.fromkeys(boundary_part.tolist()):
            sel = boundary_part == name
            points(f"/World/Boundary/{name}", np.asarray(boundary_x)[sel], np.asarray(boundary_d)[sel], BOUNDARY_RGB, "Boundary")
        UsdGeom.Xform.Define(st, "/World/Bodies")
        for name, rest, d in bodies:
            pts = points(f"/World/Bodies/{name}", rest, d, LOG_RGB, "Log")
            pts.AddTranslateOp()
            pts.AddOrientOp()
            pts.AddScaleOp()
        water = UsdGeom.Points.Define(st, "/World/Water")
        UsdShade.MaterialBindingAPI.Apply(water.GetPrim()).Bind(looks["Water"])
        if self.color == "none":
            water.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(Vt.Vec3fArray([Gf.Vec3f(*WATER_RGB)]))
        else:  # declared here, per particle: value clips give values, not attributes
            water.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
        pv = UsdGeom.PrimvarsAPI(water.GetPrim())
        for fld in self.fields:
            pv.CreatePrimvar(fld, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        _saved(st.GetRootLayer().Save(), path)

    def _ordered(self, x, ids, widths, velocities, fields):
        """The frame's water arrays sorted by id, with the zero-width pad point where the set of ids
        changed and the count did not (see the module's documentation); updates the layout."""
        ids = np.asarray(ids, np.int64)
        order = np.argsort(ids, kind="stable")
        arrays = [np.asarray(a)[order] for a in (x, ids, widths, velocities)]
        fields = {k: np.asarray(v)[order] for k, v in fields.items()}
        n = len(ids)
        length = n
        if self._layout is not None:
            prev_ids, prev_len = self._layout
            same = len(prev_ids) == n and np.array_equal(prev_ids, arrays[1])
            length = prev_len if same else (n + 1 if n == prev_len else n)
        self._layout = (arrays[1], length)
        if length > n:  # one pad point: a copy of the last point (the origin if none), zero width, id -1
            pad = lambda a, fill: np.concatenate([a, np.asarray(fill, a.dtype).reshape((1,) + a.shape[1:])])  # noqa: E731
            x0 = arrays[0][-1] if n else np.zeros(3)
            arrays = [pad(arrays[0], x0), pad(arrays[1], PAD_ID), pad(arrays[2], 0.0), pad(arrays[3], np.zeros(3))]
            fields = {k: pad(v, 0.0) for k, v in fields.items()}
        return arrays, fields

    def write_arrays(self, frame, x, ids, widths, velocities, fields, body_position=None, body_orientation=None, body_visible=None):
        """One frame: the water's positions x (m), ids, widths (m), velocities (m/s) and fields (name
        -> values, among them those named at construction and the colour field), the bodies'
        centre of mass (m), orientation (x, y, z, w) and whether each is in the run."""
        if self.frames and frame <= self.frames[-1]:
            raise ValueError(f"frame {frame} is not after the last frame written ({self.frames[-1]})")
        if self.color == "pressure" and "pressure" not in fields:
            raise ValueError("color = 'pressure' needs the frame's pressure in fields")
        if self.color != "none" and self.color_range is None:  # not given, nor from begin(sim): from this first frame's water
            self.color_range = default_color_range(self.color, np.asarray(x, np.float64).reshape(-1, 3)[:, 2])
        name = os.path.join(self.dir, f"frame_{frame:06d}.usdc")
        tmp = os.path.join(self.dir, f".tmp_frame_{frame:06d}.usdc")
        layout = self._layout
        (x, ids, widths, velocities), fields = self._ordered(x, ids, widths, velocities, fields)
        try:
            self._commit(lambda p: self._frame_layer(p, frame, x, ids, widths, velocities, fields, body_position, body_orientation, body_visible),
                         tmp, name, self._kept())
        except BaseException:
            self._layout = layout  # the frame was not written
            raise
        self.frames.append(frame)
        if len(self.frames) == 1 or not os.path.exists(os.path.join(self.dir, "manifest.usda")):
            self._write_manifest(name)
        self._write_stage()

    def _frame_layer(self, path, frame, x, ids, widths, velocities, fields, body_position, body_orientation, body_visible):
        Gf, Sdf, Usd, UsdGeom, Vt = _pxr()
        st = Usd.Stage.CreateNew(path)
        t = Usd.TimeCode(frame)
        pts = UsdGeom.Points.Define(st, "/World/Water")
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(x, np.float32)), t)
        pts.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(np.asarray(ids, np.int64)), t)
        pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.asarray(widths, np.float32)), t)
        pts.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(velocities, np.float32)), t)
        pv = UsdGeom.PrimvarsAPI(pts.GetPrim())
        for fld in self.fields:
            pv.CreatePrimvar(fld, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
                Vt.FloatArray.FromNumpy(np.asarray(fields[fld], np.float32)), t)
        if self.color != "none":
            value = np.linalg.norm(np.asarray(velocities, np.float64), axis=1) if self.color == "speed" else fields["pressure"]
            rgb = color_of(value, *self.color_range)
            pts.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(Vt.Vec3fArray.FromNumpy(rgb), t)
        if body_position is not None:
            for k, bname in enumerate(self.body_names):
                prim = st.DefinePrim(f"/World/Bodies/{bname}", "Points")
                p = body_position[k]
                q = body_orientation[k]  # x, y, z, w
                shown = True if body_visible is None else bool(body_visible[k])
                prim.CreateAttribute("xformOp:translate", Sdf.ValueTypeNames.Double3).Set(Gf.Vec3d(*map(float, p)), t)
                prim.CreateAttribute("xformOp:orient", Sdf.ValueTypeNames.Quatf).Set(Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])), t)
                prim.CreateAttribute("xformOp:scale", Sdf.ValueTypeNames.Float3).Set(Gf.Vec3f(*([1.0] * 3 if shown else [0.0] * 3)), t)
                prim.CreateAttribute("visibility", Sdf.ValueTypeNames.Token).Set("inherited" if shown else "invisible", t)
        _saved(st.GetRootLayer().Save(), path)

    def _write_manifest(self, frame_layer):
        Gf, Sdf, Usd, UsdGeom, Vt = _pxr()
        manifest = Usd.ClipsAPI.GenerateClipManifestFromLayers([Sdf.Layer.FindOrOpen(frame_layer)], "/World")
        tmp = os.path.join(self.dir, ".tmp_manifest.usda")
        self._commit(lambda p: _saved(manifest.Export(p), p), tmp, os.path.join(self.dir, "manifest.usda"))

    def _write_stage(self):
        tmp = self.path + ".tmp" + os.path.splitext(self.path)[1]
        remove_quietly(tmp)  # left by a killed run
        self._commit(self._stage_layer, tmp, self.path, "the previous stage is intact" if os.path.exists(self.path) else None)

    def _stage_layer(self, tmp):
        Gf, Sdf, Usd, UsdGeom, Vt = _pxr()
        layer = Sdf.Layer.CreateNew(tmp)
        st = Usd.Stage.Open(layer)
        rel = os.path.basename(self.dir)
        layer.subLayerPaths.append(f"./{rel}/static.usdc")
        st.SetMetadata("metersPerUnit", 1.0)
        UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.z)
        st.SetTimeCodesPerSecond(self.fps)
        st.SetFramesPerSecond(self.fps)
        st.SetStartTimeCode(self.frames[0])
        st.SetEndTimeCode(self.frames[-1])
        world = st.OverridePrim("/World")
        st.SetDefaultPrim(world)
        clips = Usd.ClipsAPI(world)
        clips.SetClipAssetPaths(Sdf.AssetPathArray([f"./{rel}/frame_{f:06d}.usdc" for f in self.frames]))
        clips.SetClipPrimPath("/World")
        clips.SetClipManifestAssetPath(Sdf.AssetPath(f"./{rel}/manifest.usda"))
        clips.SetClipActive(Vt.Vec2dArray([Gf.Vec2d(f, k) for k, f in enumerate(self.frames)]))
        clips.SetClipTimes(Vt.Vec2dArray([Gf.Vec2d(f, f) for f in self.frames]))
        data = {} if self.run_id is None else {RUN_ID_KEY: self.run_id}
        if self.color != "none":
            data[COLOR_KEY] = {"field": self.color, "unit": COLOR_FIELDS[self.color], "range": Vt.Vec2dArray([Gf.Vec2d(*self.color_range)]),
                               "map": " ".join(f"{p:g}:{r:g},{g:g},{b:g}" for p, (r, g, b) in COLOR_MAP)}
        if data:
            layer.customLayerData = data
        _saved(layer.Save(), tmp)
