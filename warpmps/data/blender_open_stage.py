"""Open a warpmps USD stage (``RUN.usdc``) in Blender: import it, colour the water, frame a camera,
and optionally render PNGs and save a ``.blend``.

Runs inside Blender's Python (it imports only ``bpy``, ``mathutils`` and the standard library)::

    blender -b --python-exit-code 1 --python blender_open_stage.py -- RUN.usdc [options]
    python_with_bpy blender_open_stage.py RUN.usdc [options]

Options: ``--fps F`` (the stage's frame rate; Blender's importer keeps 24 fps otherwise),
``--view side|oblique|top``, ``--hide NAME`` (repeatable boundary part, or ``none``; default:
``wall_y_min``), ``--render PATH`` with ``--frame F`` or ``--frames A:B[:STEP]`` (PATH with ``#``
or ``{frame}``), ``--samples N``, ``--resolution WxH``, ``--save FILE.blend``.

Prints ``blender_open_stage: wrote PATH`` for every file written; a bad argument or a missing file
ends in ``blender_open_stage: error: ...`` on stderr and exit status 2. ``warpmps blender`` runs it.
"""

import argparse
import array
import math
import os
import re
import sys

import bpy
from mathutils import Euler, Vector

PROG = "blender_open_stage"
WATER_PATH = "/World/Water"
BOUNDARY_PATH = "/World/Boundary"
BODIES_PATH = "/World/Bodies"
DEFAULT_HIDE = ["wall_y_min"]
WATER_BLUE = (0.2, 0.45, 0.9)
BOUNDARY_GREY = (0.55, 0.55, 0.55)
LOG_BROWN = (0.45, 0.28, 0.14)
BACKGROUND = (0.62, 0.7, 0.8)
GEOMETRY_TYPES = {"MESH", "POINTCLOUD", "CURVES", "CURVE", "SURFACE", "META", "FONT", "VOLUME"}


class UsageError(Exception):
    """A bad argument or a missing file: one line on stderr, exit status 2."""


def fail(msg, code=2):
    sys.stdout.flush()
    print(f"{PROG}: error: {msg}", file=sys.stderr, flush=True)
    sys.exit(code)


def wrote(path):
    print(f"{PROG}: wrote {path}", flush=True)


# ---------------------------------------------------------------------------------------- arguments
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, our prefix, exit 2
        raise UsageError(message)


def _resolution(text):
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"--resolution {text!r} must be WxH, e.g. 960x540")
    w, h = int(m.group(1)), int(m.group(2))
    if not (1 <= w <= 8192 and 1 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"--resolution {text!r}: width and height must be 1..8192")
    return w, h


def _frames(text):
    parts = text.split(":")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        vals = None
    if vals is None or len(vals) not in (2, 3):
        raise argparse.ArgumentTypeError(f"--frames {text!r} must be A:B or A:B:STEP (integers)")
    a, b = vals[0], vals[1]
    step = vals[2] if len(vals) == 3 else 1
    if a > b or step < 1:
        raise argparse.ArgumentTypeError(f"--frames {text!r}: needs A <= B and STEP >= 1")
    return a, b, step


def parse_args(argv):
    p = _Parser(prog=PROG, description="Open a warpmps USD stage in Blender; optionally render and save.")
    p.add_argument("stage", help="the USD stage (RUN.usdc)")
    p.add_argument("--fps", type=float, default=None, help="scene frame rate (the stage's framesPerSecond)")
    p.add_argument("--view", choices=("side", "oblique", "top"), default="oblique", help="camera view (default: oblique)")
    p.add_argument("--hide", action="append", default=None, metavar="NAME",
                   help="hide this boundary part (repeatable; 'none': hide nothing; default: wall_y_min)")
    p.add_argument("--render", default=None, metavar="PATH", help="render PNG(s) with Cycles on the CPU")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--frame", type=int, default=None, help="the frame to render (default: the last)")
    g.add_argument("--frames", type=_frames, default=None, metavar="A:B[:STEP]",
                   help="render every STEP-th frame of A..B (PATH needs '#' or '{frame}')")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples, 1..4096 (default: 16)")
    p.add_argument("--resolution", type=_resolution, default=(960, 540), metavar="WxH", help="image size (default: 960x540)")
    p.add_argument("--save", default=None, metavar="FILE.blend", help="save the scene as a .blend file")
    a = p.parse_args(argv)
    if a.fps is not None and not (math.isfinite(a.fps) and a.fps > 0):
        raise UsageError(f"--fps {a.fps!r} must be > 0")
    if not 1 <= a.samples <= 4096:
        raise UsageError(f"--samples {a.samples} must be 1..4096")
    if (a.frame is not None or a.frames is not None) and a.render is None:
        raise UsageError("--frame and --frames need --render PATH")
    if a.frames is not None and not has_placeholder(a.render):
        raise UsageError(f"--frames needs a '#' or '{{frame}}' in --render PATH (got {a.render!r})")
    for spec in _FRAME_FIELD.findall(a.render or ""):
        why = ""
        try:
            format(1, spec or "d")
        except (ValueError, TypeError) as e:
            why = f" ({e})"
        if why or spec[-1:] in tuple("ceEfFgG%"):  # an int formats with these, but not as an integer
            raise UsageError(f"--render {a.render!r}: '{{frame:{spec}}}' is not an integer format{why}")
    if a.save is not None and not a.save.lower().endswith(".blend"):
        raise UsageError(f"--save {a.save!r} must end in .blend")
    if not os.path.isfile(a.stage):
        raise UsageError(f"no such file: {a.stage}")
    for opt, path in (("--render", a.render), ("--save", a.save)):
        if path is not None:
            parent = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(parent):
                raise UsageError(f"{opt} {path!r}: the folder {parent} does not exist")
    return a


def script_argv(argv=None):
    argv = sys.argv if argv is None else argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return argv[1:]


_FRAME_FIELD = re.compile(r"\{frame(?::([^}]*))?\}")


def has_placeholder(path):
    return path is not None and ("#" in path or _FRAME_FIELD.search(path) is not None)


def frame_path(path, frame):
    """'{frame}' (or '{frame:04d}') -> the frame number; a run of '#' -> the number zero-padded to
    the run's length (Blender's convention)."""
    path = _FRAME_FIELD.sub(lambda m: format(frame, m.group(1) or "d"), path)
    return re.sub(r"#+", lambda m: f"{frame:0{len(m.group(0))}d}", path)


# ---------------------------------------------------------------------------------------- scene
def fps_pair(fps):
    """(render.fps, render.fps_base) with fps / fps_base == fps, exact for rates such as 50 or 12.5."""
    for k in range(1, 1002):
        n = fps * k
        if abs(n - round(n)) < 1e-6 * max(1.0, n) and 1 <= round(n) <= 32767:
            return int(round(n)), float(k)
    n = max(1, min(32767, int(math.ceil(fps))))
    return n, n / fps


def import_stage(path):
    op = bpy.ops.wm.usd_import
    known = set(op.get_rna_type().properties.keys())
    opts = dict(import_points=True, import_materials=True, set_frame_range=True, import_visible_only=True,
                import_meshes=True, import_usd_preview=True)
    opts = {k: v for k, v in opts.items() if k in known}  # options differ between Blender versions
    before = set(bpy.data.objects)
    result = op(filepath=os.path.abspath(path), **opts)
    if "FINISHED" not in result:
        fail(f"Blender could not import {path} ({', '.join(result)})", 1)
    new = [ob for ob in bpy.data.objects if ob not in before]
    if not new:
        fail(f"{path}: the stage holds nothing Blender imports (no /World prims)", 1)
    return new


def _base_name(name):
    return re.sub(r"\.\d{3}$", "", name)  # Blender's '.001' suffix; USD prim names have no '.'


def prim_path(ob):
    """The USD prim path of an imported object: from its cache modifier or constraint (animated
    prims), else from the names of the object and its parents."""
    for m in ob.modifiers:
        if m.type == "MESH_SEQUENCE_CACHE" and getattr(m, "object_path", ""):
            return m.object_path
    for c in ob.constraints:
        if c.type == "TRANSFORM_CACHE" and getattr(c, "object_path", ""):
            return c.object_path
    names = []
    o = ob
    while o is not None:
        names.append(_base_name(o.name))
        o = o.parent
    return "/" + "/".join(reversed(names))


def under(path, root):
    return path == root or path.startswith(root + "/")


def new_material(name, color=None, attribute=None, roughness=0.5):
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender < 5.0
        mat.use_nodes = True
    nt = mat.node_tree
    bsdf = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
    if bsdf is None:
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial"), None) or nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    if color is not None:
        bsdf.inputs["Base Color"].default_value = (*color, 1.0)
        mat.diffuse_color = (*color, 1.0)
    if attribute is not None:
        node = nt.nodes.new("ShaderNodeAttribute")
        node.attribute_type = "GEOMETRY"
        node.attribute_name = attribute
        node.location = (bsdf.location.x - 300, bsdf.location.y)
        nt.links.new(node.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def materials_of(ob):
    return [s.material for s in ob.material_slots if s.material is not None]


def reads_attribute(mat, name):
    nt = mat.node_tree
    if nt is None:
        return False
    return any(n.bl_idname == "ShaderNodeAttribute" and n.attribute_name == name and any(o.is_linked for o in n.outputs)
               for n in nt.nodes)


def has_attribute(ob, name, depsgraph):
    for data in (ob.evaluated_get(depsgraph).data, ob.data):
        attrs = getattr(data, "attributes", None)
        if attrs is not None and attrs.get(name) is not None:
            return True
    return False


def set_material(ob, mat):
    """Link mat to the object, not only its data: the USD cache modifier replaces a point cloud whose
    point count changes with a new one that has no materials."""
    if not hasattr(ob.data, "materials"):
        return
    ob.data.materials.clear()
    ob.data.materials.append(mat)
    for slot in ob.material_slots:
        slot.link = "OBJECT"
        slot.material = mat


def colour(objects, depsgraph):
    water = boundary = log = None
    for ob in objects:
        if ob.type not in GEOMETRY_TYPES or ob.data is None:
            continue
        path = prim_path(ob)
        if under(path, WATER_PATH):
            if any(reads_attribute(m, "displayColor") for m in materials_of(ob)):
                continue
            if has_attribute(ob, "displayColor", depsgraph):
                water = water or new_material("warpmps_water", color=WATER_BLUE, attribute="displayColor", roughness=0.25)
                set_material(ob, water)
            else:
                set_material(ob, new_material("warpmps_water_blue", color=WATER_BLUE, roughness=0.25))
        elif under(path, BOUNDARY_PATH) and not materials_of(ob):
            boundary = boundary or new_material("warpmps_boundary", color=BOUNDARY_GREY, roughness=0.8)
            set_material(ob, boundary)
        elif under(path, BODIES_PATH) and not materials_of(ob):
            log = log or new_material("warpmps_log", color=LOG_BROWN, roughness=0.7)
            set_material(ob, log)


def name_bodies(objects):
    """An Xform over one shape (older stages: /World/Bodies/log_000/particles) is merged into one
    object named after the shape ('particles', 'particles.001', ...): name it after the body."""
    for ob in objects:
        for c in ob.constraints:
            path = getattr(c, "object_path", "") if c.type == "TRANSFORM_CACHE" else ""
            if under(path, BODIES_PATH) and path != BODIES_PATH:
                name = path.rsplit("/", 1)[-1]
                if _base_name(ob.name) != name and name not in bpy.data.objects:
                    ob.name = name


def boundary_parts(objects):
    """{part name: [objects]}: the geometry under /World/Boundary, named by its prim's name."""
    parts = {}
    for ob in objects:
        if ob.type in GEOMETRY_TYPES and under(prim_path(ob), BOUNDARY_PATH):
            parts.setdefault(prim_path(ob).rsplit("/", 1)[-1], []).append(ob)
    return parts


def hide_parts(objects, names, default):
    parts = boundary_parts(objects)
    hidden = []
    for name in names:
        if name.lower() == "none":
            continue
        if name not in parts:
            if default:
                continue  # an older stage without the default part
            known = ", ".join(sorted(parts)) or "none"
            fail(f"--hide {name!r} is not a boundary part of the stage; known parts: {known} (or 'none')")
        for ob in parts[name]:
            ob.hide_viewport = True
            ob.hide_render = True
            try:
                ob.hide_set(True)
            except RuntimeError:
                pass
            hidden.append(ob)
    return hidden


def _point_bounds(ob):
    """Local (min, max) corners of a point cloud, radii included; None when empty."""
    n = len(ob.data.points)
    if n == 0:
        return None
    pos = array.array("f", bytes(12 * n))
    ob.data.attributes["position"].data.foreach_get("vector", pos)
    r = 0.0
    rad = ob.data.attributes.get("radius")
    if rad is not None and rad.data_type == "FLOAT":
        rr = array.array("f", bytes(4 * n))
        rad.data.foreach_get("value", rr)
        r = max(rr)
    lo = Vector((min(pos[0::3]) - r, min(pos[1::3]) - r, min(pos[2::3]) - r))
    hi = Vector((max(pos[0::3]) + r, max(pos[1::3]) + r, max(pos[2::3]) + r))
    return lo, hi


def scene_bounds(objects, depsgraph):
    """World (min, max) over the visible, non-degenerate imported geometry."""
    lo = Vector((math.inf,) * 3)
    hi = Vector((-math.inf,) * 3)
    for ob in objects:
        if ob.type not in GEOMETRY_TYPES or ob.hide_render or ob.hide_viewport:
            continue
        e = ob.evaluated_get(depsgraph)
        mw = e.matrix_world
        if abs(mw.to_3x3().determinant()) < 1e-15:  # scaled to zero (a body not yet in the scene)
            continue
        if e.type == "POINTCLOUD":
            b = _point_bounds(e)
            if b is None:
                continue
            corners = [Vector((x, y, z)) for x in (b[0].x, b[1].x) for y in (b[0].y, b[1].y) for z in (b[0].z, b[1].z)]
        else:
            corners = [Vector(c) for c in e.bound_box]
        world = [mw @ c for c in corners]
        clo = Vector([min(c[i] for c in world) for i in range(3)])
        chi = Vector([max(c[i] for c in world) for i in range(3)])
        if max(chi - clo) <= 1e-9 or not all(map(math.isfinite, (*clo, *chi))):
            continue
        for i in range(3):
            lo[i] = min(lo[i], clo[i])
            hi[i] = max(hi[i], chi[i])
    if not all(map(math.isfinite, (*lo, *hi))):
        lo, hi = Vector((-1.0, -1.0, -1.0)), Vector((1.0, 1.0, 1.0))
    return lo, hi


def add_camera(scene, view, lo, hi, aspect):
    """A camera framing the box lo..hi; aspect = width / height of the image."""
    centre = (lo + hi) / 2
    size = hi - lo
    diag = max(size.length, 1e-3)
    margin = 1.08
    cam = bpy.data.cameras.new("Camera")
    ob = bpy.data.objects.new("Camera", cam)
    scene.collection.objects.link(ob)
    scene.camera = ob
    if view in ("side", "top"):
        cam.type = "ORTHO"
        if view == "side":  # looking along +y, z up
            ob.rotation_euler = Euler((math.pi / 2, 0.0, 0.0))
            ob.location = (centre.x, lo.y - diag, centre.z)
            w, h = size.x, size.z
        else:  # looking down -z, y up
            ob.rotation_euler = Euler((0.0, 0.0, 0.0))
            ob.location = (centre.x, centre.y, hi.z + diag)
            w, h = size.x, size.y
        # ortho_scale spans the image's longer side
        cam.ortho_scale = margin * max(w, h * aspect) if aspect >= 1 else margin * max(w / aspect, h)
        cam.clip_start = diag * 1e-3
        cam.clip_end = diag * 3 + size.length
        return ob
    # oblique: from -y, a little upstream (-x) and above (30 deg elevation), perspective
    el, az = math.radians(30.0), math.radians(30.0)
    back = Vector((-math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)))  # target -> camera
    forward = -back
    quat = forward.to_track_quat("-Z", "Y")
    rot = quat.to_matrix()
    right, up = rot.col[0], rot.col[1]
    cam.type = "PERSP"
    cam.lens = 35.0
    cam.sensor_fit = "AUTO"
    half = math.atan(cam.sensor_width / 2 / cam.lens)  # along the image's longer side
    tan_w = math.tan(half) if aspect >= 1 else math.tan(half) * aspect
    tan_h = tan_w / aspect
    dist = 0.0
    for x in (lo.x, hi.x):
        for y in (lo.y, hi.y):
            for z in (lo.z, hi.z):
                p = Vector((x, y, z)) - centre
                d = p.dot(back)
                dist = max(dist, d + abs(p.dot(right)) / tan_w, d + abs(p.dot(up)) / tan_h)
    dist = max(dist * margin, diag * 0.1)
    ob.location = centre + back * dist
    ob.rotation_mode = "QUATERNION"
    ob.rotation_quaternion = quat
    cam.clip_start = max(dist - diag, dist * 1e-3) * 0.01
    cam.clip_end = dist + diag * 2
    return ob


def add_lighting(scene):
    sun = bpy.data.lights.new("Sun", "SUN")
    sun.energy = 2.5
    sun.angle = math.radians(5.0)
    ob = bpy.data.objects.new("Sun", sun)
    ob.rotation_euler = Euler((math.radians(40.0), 0.0, math.radians(-30.0)))  # from above, on the -y side
    scene.collection.objects.link(ob)
    if scene.world is None:
        world = bpy.data.worlds.new("World")
        if world.node_tree is None:  # Blender < 5.0
            world.use_nodes = True
        bg = next((n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground"), None)
        if bg is not None:
            bg.inputs["Color"].default_value = (*BACKGROUND, 1.0)
            bg.inputs["Strength"].default_value = 0.6
        world.color = BACKGROUND
        scene.world = world


def setup_render(scene, samples, resolution):
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    try:
        import _cycles

        oidn = bool(getattr(_cycles, "with_openimagedenoise", False))
    except ImportError:
        oidn = False
    scene.cycles.use_denoising = oidn
    if oidn:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    try:  # the colours as given (displayColor may be a colour map), not AgX's desaturated ones
        scene.view_settings.view_transform = "Standard"
    except TypeError:
        pass


def render_frame(scene, frame, path):
    scene.frame_set(frame)
    bpy.ops.render.render(write_still=False)
    img = bpy.data.images.get("Render Result")
    if img is None:
        fail(f"Blender rendered no image for frame {frame}", 1)
    img.save_render(filepath=path, scene=scene)
    if not os.path.isfile(path):
        fail(f"Blender did not write {path}", 1)
    wrote(path)


def main(argv=None):
    try:
        args = parse_args(script_argv(argv))
    except UsageError as e:
        fail(str(e))
    if bpy.app.version < (4, 2, 0):
        fail(f"needs Blender 4.2 or later (this is Blender {bpy.app.version_string})", 1)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    objects = import_stage(args.stage)
    if args.fps is not None:
        scene.render.fps, scene.render.fps_base = fps_pair(args.fps)
    start, end = scene.frame_start, scene.frame_end
    if args.frame is not None and not start <= args.frame <= end:
        fail(f"--frame {args.frame} is outside the stage's frames {start}..{end}")
    if args.frames is not None and not (start <= args.frames[0] and args.frames[1] <= end):
        fail(f"--frames {args.frames[0]}:{args.frames[1]} is outside the stage's frames {start}..{end}")

    scene.frame_set(start)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    colour(objects, depsgraph)
    name_bodies(objects)
    names = DEFAULT_HIDE if args.hide is None else args.hide
    hide_parts(objects, names, default=args.hide is None)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    lo, hi = scene_bounds(objects, depsgraph)
    w, h = args.resolution
    add_camera(scene, args.view, lo, hi, w / h)
    add_lighting(scene)
    setup_render(scene, args.samples, args.resolution)

    if args.render is not None:
        if args.frames is not None:
            a, b, step = args.frames
            frames = list(range(a, b + 1, step))
        else:
            frames = [end if args.frame is None else args.frame]
        paths = [frame_path(args.render, f) if has_placeholder(args.render) else args.render for f in frames]
        if len(frames) > 1 and len(set(paths)) < len(paths):
            fail(f"--render {args.render!r} gives the same file for several frames")
        for f, path in zip(frames, paths):
            render_frame(scene, f, os.path.abspath(path))
    scene.frame_set(start)
    if args.save is not None:
        path = os.path.abspath(args.save)
        bpy.ops.wm.save_as_mainfile(filepath=path, check_existing=False)
        wrote(path)


if __name__ == "__main__":
    main()
