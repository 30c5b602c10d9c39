"""USD export: time-sampled particle points and body transforms that play in usdview, Blender and
Omniverse. ``pxr`` (usd-core) is imported only here.

Layout of ``CASE.usdc`` (the stage a viewer opens):

- stage metadata: ``metersPerUnit = 1``, ``upAxis = Z``, ``timeCodesPerSecond`` =
  ``framesPerSecond`` = the frame rate, start and end time codes (integer frames);
- ``/World/Boundary``: wall particles as ``UsdGeom.Points`` (written once, in
  ``CASE.usd_frames/static.usdc``, a sublayer);
- ``/World/Water``: ``UsdGeom.Points`` with time-sampled ``points`` (m), ``ids``, ``widths``
  (particle diameters, m), ``velocities`` (m/s) and one primvar per chosen field (``pressure`` in
  Pa, ``number_density``);
- ``/World/Bodies/<name>``: one ``Xform`` per log with time-sampled ``xformOp:translate`` (centre of
  mass, m) and ``xformOp:orient`` (unit quaternion), over a static ``Points`` child holding the
  body's rest shape.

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


def check_options(kinds, fields, kinds_label="kinds", fields_label="fields"):
    """Refuse particle kinds or per-particle fields that cannot be exported (ConfigError naming the
    option and the allowed values)."""
    from ..config import ConfigError

    for k in kinds:
        if k not in KIND_NAMES:
            raise ConfigError(f"{kinds_label}: {k!r} is not a particle kind; allowed: {', '.join(KIND_NAMES)}")
    for fld in fields:
        if fld not in FIELDS:
            raise ConfigError(f"{fields_label}: {fld!r} is not exportable; allowed: {', '.join(FIELDS)} or none")


class UsdWriter:
    """Writes one frame at a time. Args: path (``.usdc`` or ``.usda``), fps (frames per second),
    kinds (particle kinds shown as water points), fields (primvars: ``pressure``,
    ``number_density``), run_id (a string stored in the stage's customLayerData as
    ``warpmps_run_id``; None: none)."""

    def __init__(self, path, fps, kinds=("fluid",), fields=("pressure",), run_id=None):
        if not (isinstance(fps, (int, float)) and fps > 0):
            raise ValueError(f"fps = {fps!r} must be > 0")
        check_options(kinds, fields)
        self.path = os.fspath(path)
        self.fps = float(fps)
        self.kinds = tuple(kinds)
        self.fields = tuple(fields)
        stem, _ = os.path.splitext(self.path)
        self.dir = stem + ".usd_frames"
        self.frames = []  # frame numbers written
        self.body_names = []
        self.run_id = None if run_id is None else str(run_id)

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
        return int(round(t * self.fps))

    def begin(self, sim):
        """Write the static layer (boundaries, body shapes) and the manifest."""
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
        self.begin_arrays(x[wall], d[wall], bodies, slope_angle=float(sim.attrs.get("slope_angle", 0.0)))

    def snapshot(self, sim):
        """Copy what a frame needs from the device (the only part that must wait for the GPU);
        returns the arguments of :meth:`write_arrays`."""
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        sel = np.isin(kind, [KIND_NAMES[k] for k in self.kinds])
        fields = {f: getattr(sim.state, FIELDS[f][0]).numpy()[:n][sel] for f in self.fields}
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
        """Continue a stage after a restart: keep the frames up to the simulation's time."""
        import glob

        self.body_names = list(sim.body_names) if sim.model.body_count else []
        if self.run_id is None and os.path.exists(self.path):  # the restarted run keeps its id
            try:
                self.run_id = stage_run_id(self.path)
            except Exception:
                pass
        if not os.path.exists(os.path.join(self.dir, "static.usdc")):
            self.begin(sim)
        now = self.frame_of(sim.time)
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
            self._write_manifest(os.path.join(self.dir, f"frame_{kept[-1]:06d}.usdc"))
            self._write_stage()

    # ------------------------------------------------------------------ from arrays
    def begin_arrays(self, boundary_x, boundary_d, bodies, slope_angle=0.0):
        """bodies: [(name, rest offsets [N, 3], diameters [N])]. slope_angle (rad): a scene in a
        channel frame (x along a bed sloping down by this angle) is shown rotated back to the
        world by a rotation about y on /World."""
        try:
            os.makedirs(self.dir, exist_ok=True)
        except OSError as e:
            raise write_error(e, self.dir) from e
        self.body_names = [b[0] for b in bodies]
        self._commit(lambda tmp: self._static_layer(tmp, boundary_x, boundary_d, bodies, slope_angle), os.path.join(self.dir, ".tmp_static.usdc"),
                     os.path.join(self.dir, "static.usdc"))

    def _static_layer(self, path, boundary_x, boundary_d, bodies, slope_angle):
        Gf, Sdf, Usd, UsdGeom, Vt = _pxr()
        st = Usd.Stage.CreateNew(path)
        world = UsdGeom.Xform.Define(st, "/World")
        if slope_angle:
            world.AddRotateYOp().Set(float(np.degrees(slope_angle)))
        if len(boundary_x):
            pts = UsdGeom.Points.Define(st, "/World/Boundary")
            pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(boundary_x, np.float32)))
            pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.asarray(boundary_d, np.float32)))
            pts.CreateDisplayColorPrimvar().Set(Vt.Vec3fArray([Gf.Vec3f(0.55, 0.55, 0.55)]))
        UsdGeom.Scope.Define(st, "/World/Bodies")
        for name, rest, d in bodies:
            xf = UsdGeom.Xform.Define(st, f"/World/Bodies/{name}")
            xf.AddTranslateOp()
            xf.AddOrientOp()
            pts = UsdGeom.Points.Define(st, f"/World/Bodies/{name}/particles")
            pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.asarray(rest, np.float32)))
            pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy(np.asarray(d, np.float32)))
            pts.CreateDisplayColorPrimvar().Set(Vt.Vec3fArray([Gf.Vec3f(0.55, 0.35, 0.2)]))
        water = UsdGeom.Points.Define(st, "/World/Water")
        water.CreateDisplayColorPrimvar().Set(Vt.Vec3fArray([Gf.Vec3f(0.2, 0.45, 0.9)]))
        pv = UsdGeom.PrimvarsAPI(water.GetPrim())
        for fld in self.fields:  # declared here: value clips give values, not attributes
            pv.CreatePrimvar(fld, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
        _saved(st.GetRootLayer().Save(), path)

    def write_arrays(self, frame, x, ids, widths, velocities, fields, body_position=None, body_orientation=None, body_visible=None):
        if self.frames and frame <= self.frames[-1]:
            raise ValueError(f"frame {frame} is not after the last frame written ({self.frames[-1]})")
        name = os.path.join(self.dir, f"frame_{frame:06d}.usdc")
        tmp = os.path.join(self.dir, f".tmp_frame_{frame:06d}.usdc")
        self._commit(lambda p: self._frame_layer(p, frame, x, ids, widths, velocities, fields, body_position, body_orientation, body_visible),
                     tmp, name, self._kept())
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
        for fld, values in fields.items():
            pv.CreatePrimvar(fld, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
                Vt.FloatArray.FromNumpy(np.asarray(values, np.float32)), t)
        if body_position is not None:
            for k, bname in enumerate(self.body_names):
                prim = st.DefinePrim(f"/World/Bodies/{bname}", "Xform")
                p = body_position[k]
                q = body_orientation[k]  # x, y, z, w
                prim.CreateAttribute("xformOp:translate", Sdf.ValueTypeNames.Double3).Set(Gf.Vec3d(*map(float, p)), t)
                prim.CreateAttribute("xformOp:orient", Sdf.ValueTypeNames.Quatf).Set(Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2])), t)
                if body_visible is not None:
                    prim.CreateAttribute("visibility", Sdf.ValueTypeNames.Token).Set("inherited" if body_visible[k] else "invisible", t)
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
        if self.run_id is not None:
            layer.customLayerData = {RUN_ID_KEY: self.run_id}
        _saved(layer.Save(), tmp)
