"""SceneBuilder: turns geometry (fluid blocks, tank walls) into particle arrays, then a Model and State.

Particles sit on a cubic lattice of spacing d, at cell centres ``lo + (i + 1/2) d``. A tank wall is
``wall_layers`` layers of wall particles (they carry pressure) backed by ``dummy_layers`` layers of
dummy particles (number density only), enough to fill the r_e = 2.1 d support of the first layer.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import ops
from .config import ConfigError, check_range, check_vector
from .memory import check_device, check_lattice, lattice_dims
from .model import KIND_NAMES, Model
from .state import State


class SceneBuilder:
    """Collects a scene: particles (directly, or from solids, fluid regions and bodies), the
    emitters and diagnostics of its step, root attributes for the run file and the bodies' fates.

    Args:
        d0: lattice spacing = reference particle diameter (m).
        rho0: water density (kg/m^3).
        device: the Warp device that inside tests of meshes and the overlap check run on.

    Attributes a scene may set: ``capacity`` (particle slots, for scenes that add particles;
    None: the initial count), ``domain_margin`` (m, the guard box around the initial particles;
    None: 25 % of the largest side), ``attrs`` (root attributes of the run file).
    """

    def __init__(self, d0: float, rho0: float = 1000.0, device="cpu"):
        check_range("d0", d0, 0.0, None, lo_open=True)
        check_range("rho0", rho0, 0.0, None, lo_open=True)
        self.d0 = float(d0)
        self.rho0 = float(rho0)
        self.device = device
        from . import runtime

        runtime.init()  # quiet unless WARPMPS_VERBOSE
        self.memory_estimate = 0.0  # bytes of particle arrays on the device, estimated at finalize
        self._lattice_dims = 1
        self._x, self._v, self._kind, self._d, self._rho, self._body = [], [], [], [], [], []
        self._rest = []
        self._part = []  # per add_particles call: boundary part codes (int16, -1: none), indices into part_names
        self.part_names = []  # named parts of the boundary (floor, wall_y_min, deck, a solid's name, ...), for viewers
        self.bodies = []  # per body: dict(mass, inv_inertia, q, v, w, name)
        self.diagnostics = []
        self.emitters = []
        self.attrs = {}
        self.fates = None
        self.body_shapes = None
        self.capacity = None
        self.domain_margin = None
        self.solids = {}  # name -> (first particle id, one past the last)
        self.origin = (0.0, 0.0, 0.0)  # lattice of add_solid / add_fluid: cell centres origin + (i + 1/2) d0 (m)
        self._solids, self._fluids, self._built = [], [], False

    # ------------------------------------------------------------------ step parts and outputs
    def add_diagnostic(self, *diagnostics):
        """Sample these diagnostics (see :mod:`warpmps.diagnostics`) at every output time; an
        object with ``diagnostics()`` (several series from one pass) adds each of them."""
        for d in diagnostics:
            if hasattr(d, "diagnostics") and not hasattr(d, "sample"):
                self.add_diagnostic(*d.diagnostics())
                continue
            if not getattr(d, "name", "") or not hasattr(d, "sample"):
                raise ValueError(f"diagnostic {d!r} needs a name and a sample(sim) method")
            if any(x.name == d.name for x in self.diagnostics) or d.name == "time":
                raise ValueError(f"diagnostic name {d.name!r} is used twice: each series needs its own name")
            self.diagnostics.append(d)
        return diagnostics[0] if len(diagnostics) == 1 else diagnostics

    def add_emitter(self, emitter):
        """Run ``emitter.stage(solver)`` after each step's commit (inflow, outflow, feeder of
        :mod:`warpmps.emitters`), in the order added. Particles come and go: set ``capacity``."""
        if not hasattr(emitter, "stage"):
            raise ValueError(f"emitter {emitter!r} needs a stage(solver) method")
        if hasattr(emitter, "register"):
            emitter.register(self)
        self.emitters.append(emitter)
        return emitter

    def set_fates(self, fates):
        """``fates(sim) -> [str per body]``, written as /bodies/fate (e.g. the bridge's logs)."""
        if not callable(fates):
            raise ValueError("fates must be a callable fates(sim) -> list of strings, one per body")
        self.fates = fates

    def solid_ids(self, name):
        """(first id, one past the last id) of the particles of the solid ``name``."""
        if name not in self.solids:
            raise ValueError(f"solid {name!r} is not in this scene: named solids are {', '.join(self.solids) or 'none'}")
        return self.solids[name]

    @property
    def count(self):
        return int(sum(len(a) for a in self._x))

    def add_particles(self, x, kind, diameter=None, density=None, velocity=None, body=-1, part=None):
        """Append particles (x: [N, 3] in m; kind: a name from KIND_NAMES; diameter (m) and density
        (kg/m^3): one value or one per particle, finite and > 0; velocity (m/s): [3] or [N, 3]).
        ``part``: the boundary part these particles belong to (a name, or one name per particle;
        None: none), so that viewers can show or hide e.g. the near wall (:attr:`part_names`)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        n = len(x)
        if kind not in KIND_NAMES:
            raise ValueError(f"kind = {kind!r}: choose one of {', '.join(KIND_NAMES)}")
        d = np.broadcast_to(np.asarray(self.d0 if diameter is None else diameter, np.float64), (n,)).copy()
        rho = np.broadcast_to(np.asarray(self.rho0 if density is None else density, np.float64), (n,)).copy()
        v = np.zeros((n, 3)) if velocity is None else np.array(np.broadcast_to(np.asarray(velocity, np.float64), (n, 3)))
        for name, val, positive in (("x", x, False), ("diameter", d, True), ("density", rho, True), ("velocity", v, False)):
            bad = ~np.isfinite(val) | ((val <= 0.0) if positive else False)
            if np.any(bad):
                k = int(np.argmax(bad.reshape(n, -1).any(axis=1)))
                rng = "finite and > 0" if positive else "finite"
                raise ValueError(f"{name} of particle {k} of this call = {val[k].tolist()}: allowed {rng}")
        self._x.append(x)
        self._kind.append(np.full(n, KIND_NAMES[kind], np.int32))
        self._d.append(d)
        self._rho.append(rho)
        self._v.append(v)
        self._body.append(np.full(n, body, np.int32))
        self._rest.append(np.zeros((n, 3)))
        self._part.append(self._part_codes(part, n))
        return slice(self.count - n, self.count)

    def _part_codes(self, part, n):
        if part is None:
            return np.full(n, -1, np.int16)
        names = np.broadcast_to(np.asarray(part, dtype=object), (n,))
        codes = np.empty(n, np.int16)
        for name in dict.fromkeys(names.tolist()):
            if not isinstance(name, str) or not name.isidentifier():
                raise ValueError(f"part = {name!r}: a part name is a non-empty identifier (letters, digits, _; not starting with a digit)")
            if name not in self.part_names:
                self.part_names.append(name)
            codes[names == name] = self.part_names.index(name)
        return codes

    @property
    def particle_part(self):
        """Each particle's boundary part code (int16, by particle id; -1: none), an index into
        :attr:`part_names`."""
        return np.concatenate(self._part) if self._part else np.zeros(0, np.int16)

    def add_body(self, shape, position, orientation=(0.0, 0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0),
                 angular_velocity=(0.0, 0.0, 0.0), name="body"):
        """Append a rigid body and return its index.

        Args:
            shape: a :class:`warpmps.bodies.BodyShape` (particle offsets in the body frame, kinds
                ``rigid`` / ``small_rigid``, diameters (m), density (kg/m^3)).
            position (m): world position of the shape's origin; orientation: unit quaternion
                (x, y, z, w), body frame to world.
            velocity (m/s): velocity of the centre of mass; angular_velocity (rad/s), world frame.
        """
        from .bodies import body_mass_properties, quat_to_matrix

        q = np.asarray(orientation, np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0:
            raise ValueError(f"orientation = {orientation!r} must be a non-zero quaternion (x, y, z, w)")
        q = q / np.linalg.norm(q)
        pos = np.asarray(position, np.float64).reshape(3)
        vel = np.asarray(velocity, np.float64).reshape(3)
        omega = np.asarray(angular_velocity, np.float64).reshape(3)
        for name_, val in (("position", pos), ("velocity", vel), ("angular_velocity", omega)):
            if not np.all(np.isfinite(val)):
                raise ValueError(f"{name_} = {val!r} must be three finite numbers")
        mass, com, inv_inertia, inertia = body_mass_properties(shape)
        rot = quat_to_matrix(q)
        rest = shape.points - com
        world = pos + (shape.points) @ rot.T
        com_world = pos + rot @ com
        k = len(self.bodies)
        omega = rot @ inv_inertia @ inertia @ rot.T @ omega  # no spin about an axis without inertia (collinear body)
        u = vel + np.cross(omega, (rest @ rot.T))
        for kind in np.unique(shape.kinds):
            sel = shape.kinds == kind
            self.add_particles(world[sel], str(kind), diameter=shape.diameters[sel], density=shape.density,
                               velocity=u[sel], body=k)
            self._rest[-1] = rest[sel]
        self.bodies.append({"mass": mass, "inv_inertia": inv_inertia, "q": np.concatenate([com_world, q]), "v": vel,
                            "w": omega, "L": rot @ inertia @ rot.T @ omega,
                            "name": name, "volume": float(np.sum(shape.diameters**3)), "particles": len(shape.points)})
        return k

    def _check_lattice(self, counts, what):
        """memory.check_lattice, remembering over how many axes the scene grows with 1/d0."""
        check_lattice(counts, self.d0, what)
        self._lattice_dims = max(self._lattice_dims, lattice_dims(counts))

    def _check_lattice_of_solids(self, shape3, span):
        """_check_lattice on the solids' box; a refusal names the box's size and, where a mesh spans
        at least half of it, the largest mesh and the unit its file was read in (a mesh drawn in
        millimetres and read as metres is the usual cause of an enormous box)."""
        from . import geometry

        what = "the solids' bounding box ({} m)".format(" x ".join(f"{v:.4g}" for v in span))
        try:
            self._check_lattice(shape3, what)
            cells = int(np.prod(shape3))
            if cells > 2e8:
                raise ConfigError(f"the solids span {shape3} lattice cells at d0 = {self.d0:g} m ({cells:.3g}): allowed up to 2e8; use a larger d0")
        except ConfigError as e:
            shapes = [entry[0] for entry in self._solids + self._fluids]
            meshes = [(float(np.max(np.ptp(m.mesh.vertices, axis=0))), m.name) for m in shapes if isinstance(m, geometry.MeshSolid)]
            size, name = max(meshes, default=(0.0, None), key=lambda m: m[0])  # by size alone: names may be None
            if size < 0.5 * float(np.max(span)):  # no mesh, or none that makes the box this large: no unit hint
                raise
            raise ConfigError(f"{e}. The largest mesh, {name!r}, is {size:.4g} m across: STL, OBJ and PLY files carry no unit "
                              "and are read as metres, so a mesh drawn in millimetres needs MeshSolid(..., scale=0.001)") from None

    def lattice(self, lo, hi, d=None):
        """Cell centres of a lattice of spacing d filling the box [lo, hi)."""
        d = self.d0 if d is None else d
        lo = np.asarray(lo, np.float64)
        hi = np.asarray(hi, np.float64)
        raw = [max(float(hi[a] - lo[a]) / d, 0.0) for a in range(3)]
        self._check_lattice(raw, "a block of particles")  # before NumPy allocates it
        counts = np.asarray([round(c) for c in raw], dtype=np.int64)
        axes = [lo[a] + (np.arange(counts[a]) + 0.5) * d for a in range(3)]
        g = np.meshgrid(*axes, indexing="ij")
        return np.stack([c.ravel() for c in g], axis=1)

    def add_fluid_block(self, lo, hi, velocity=None):
        """Water particles filling the box [lo, hi) (m)."""
        lo, hi = _box("add_fluid_block", lo, hi)
        return self.add_particles(self.lattice(lo, hi), "fluid", velocity=velocity)

    def add_tank(self, lo, hi, wall_layers=1, dummy_layers=2, open_top=True):
        """Walls around the inner box [lo, hi) (m): a floor, four side walls and, unless open_top,
        a lid. Layer 1..wall_layers (counted outward, Chebyshev distance in cells) are wall
        particles, the next dummy_layers are dummy particles."""
        d = self.d0
        lo, hi = _box("add_tank", lo, hi)
        _check_layers(wall_layers, dummy_layers)
        layers = wall_layers + dummy_layers
        self._check_lattice([float(hi[a] - lo[a]) / d + 2 * layers for a in range(3)], "the tank")
        n_in = np.round((hi - lo) / d).astype(int)
        idx = [np.arange(-layers, n_in[a] + layers) for a in range(3)]
        if open_top:
            idx[2] = np.arange(-layers, n_in[2])
        g = np.meshgrid(*idx, indexing="ij")
        out = [np.maximum(np.maximum(-g[a], g[a] - (n_in[a] - 1)), 0) for a in range(3)]
        layer = np.maximum(np.maximum(out[0], out[1]), out[2])
        pos = np.stack([lo[a] + (g[a] + 0.5) * d for a in range(3)], axis=-1)
        wall = (layer >= 1) & (layer <= wall_layers)
        dummy = (layer > wall_layers) & (layer <= layers)
        # the face each particle belongs to, the floor first, then the side walls (y), then the ends (x)
        faces = [("floor", -g[2]), ("lid", g[2] - (n_in[2] - 1)), ("wall_y_min", -g[1]), ("wall_y_max", g[1] - (n_in[1] - 1)),
                 ("wall_x_min", -g[0]), ("wall_x_max", g[0] - (n_in[0] - 1))]
        part = np.full(layer.shape, "", dtype=object)
        for name, out_ in reversed(faces):
            part[out_ > 0] = name
        self.add_particles(pos[wall], "wall", part=part[wall])
        self.add_particles(pos[dummy], "dummy", part=part[dummy])

    # ------------------------------------------------------------------ solids and regions (geometry)
    def add_solid(self, shape, name=None, wall_layers=1, dummy_layers=2):
        """A fixed solid: the lattice cells (centres ``origin + (i + 1/2) d0``) inside ``shape`` (any
        :mod:`warpmps.geometry` shape: a primitive, a channel, a pier or a closed mesh, tested on
        the builder's device) hold wall particles within ``wall_layers`` cells (Chebyshev
        distance) of the open space and dummy particles in the next ``dummy_layers``; deeper
        cells hold none. Solids are filled together when the scene is finalized (or at
        :meth:`build_solids`), so touching solids form one wall; a cell inside two solids belongs
        to the first added. The solid's particles get contiguous ids, recorded under ``name``
        (default: the shape's name) in ``solids``, for force diagnostics. A shape that holds no
        lattice cell, or a mesh filled to less than half its volume, is refused as too thin for
        the lattice."""
        if self._built:
            raise ValueError("add_solid after build_solids: add every solid before the solids are filled")
        if not hasattr(shape, "inside") or not hasattr(shape, "bounds"):
            raise ValueError(f"shape = {shape!r} must be a warpmps.geometry shape (bounds() and inside(points, device))")
        _check_layers(wall_layers, dummy_layers)
        name = name or getattr(shape, "name", None) or f"solid_{len(self._solids)}"
        if name in {s[1] for s in self._solids}:
            raise ValueError(f"solid name {name!r} is used twice: give each solid its own name")
        self._solids.append((shape, name, int(wall_layers), int(dummy_layers)))
        return name

    def add_fluid(self, region, below=None, velocity=None, kind="fluid"):
        """Water filling the lattice cells inside ``region`` (a :mod:`warpmps.geometry` shape, e.g.
        a closed mesh or a box) that are below z = ``below`` (m, if given) and inside no solid
        of this builder; ``velocity`` (m/s) [3]; ``kind`` "fluid" or "inflow" (an inflow buffer).
        Filled after the solids, in the order added; a cell already filled is not filled twice."""
        if self._built:
            raise ValueError("add_fluid after build_solids: add every fluid region before the solids are filled")
        if not hasattr(region, "inside") or not hasattr(region, "bounds"):
            raise ValueError(f"region = {region!r} must be a warpmps.geometry shape (bounds() and inside(points, device))")
        if kind not in ("fluid", "inflow"):
            raise ValueError(f"kind = {kind!r}: choose 'fluid' or 'inflow'")
        if below is not None:
            check_range("below", below)
        v = None if velocity is None else check_vector("velocity", velocity, unit="m/s")
        self._fluids.append((region, None if below is None else float(below), v, kind))

    def build_solids(self):
        """Fill the solids and fluid regions added so far (finalize does it if not done); after
        this, ``solids`` holds every named solid's id range and ``count`` includes them."""
        from . import geometry

        if self._built:
            return
        self._built = True
        if not self._solids and not self._fluids:
            return
        d = self.d0
        origin = check_vector("origin", self.origin, note="the lattice of add_solid and add_fluid")
        boxes = [s[0].bounds() for s in self._solids]
        finite = [r[0].bounds() for r in self._fluids]
        finite = [(lo, hi) for lo, hi in finite if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))]
        if not boxes and not finite:
            raise ValueError("add_fluid: a region without finite bounds needs solids around it")
        lo = np.min([b[0] for b in boxes + finite], axis=0)
        hi = np.max([b[1] for b in boxes + finite], axis=0)
        pad = max([wl + dl for _, _, wl, dl in self._solids], default=0) + 1
        i0 = np.floor((lo - origin) / d).astype(np.int64) - pad
        i1 = np.ceil((hi - origin) / d).astype(np.int64) + pad
        shape3 = tuple(int(v) for v in (i1 - i0))
        self._check_lattice_of_solids(shape3, hi - lo)
        axes = [origin[a] + (np.arange(i0[a], i1[a]) + 0.5) * d for a in range(3)]
        g = np.meshgrid(*axes, indexing="ij")
        pts = np.stack([c.ravel() for c in g], axis=1)
        owner = np.full(len(pts), -1, np.int32)
        for k, (shape, name, wl, dl) in enumerate(self._solids):
            slo, shi = shape.bounds()
            slo = np.where(np.isfinite(slo), slo, -np.inf)
            if getattr(shape, "unbounded_below", False):
                slo = np.array([slo[0], slo[1], -np.inf])
            sel = np.nonzero(np.all((pts >= slo - d) & (pts <= shi + d), axis=1))[0]
            ins = np.asarray(shape.inside(pts[sel], self.device), bool)
            n_in = int(ins.sum())
            if n_in == 0:
                raise ValueError(f"solid {name!r} is too thin for the lattice: it holds no lattice cell centre at d0 = {d:g} m "
                                 f"(bounds {np.round(slo, 6).tolist()} to {np.round(shi, 6).tolist()} m)")
            vol = shape.volume() if hasattr(shape, "volume") else None
            if vol is not None and n_in * d**3 < 0.5 * vol:
                raise ValueError(f"solid {name!r} is too thin for the lattice at d0 = {d:g} m: its cells fill {n_in * d**3:.4g} m^3 "
                                 f"of its {vol:.4g} m^3 (allowed: at least half): parts thinner than d0; use a smaller d0 or thicken them")
            fresh = sel[ins & (owner[sel] < 0)]
            owner[fresh] = k
        solid = (owner >= 0).reshape(shape3)
        open_ = ~solid
        dist = np.full(shape3, np.iinfo(np.int32).max, np.int32)
        reach = open_.copy()
        for k in range(1, pad):
            reach = geometry.dilate(reach, 1)
            newly = reach & solid & (dist == np.iinfo(np.int32).max)
            dist[newly] = k
        dist = dist.ravel()
        for k, (shape, name, wl, dl) in enumerate(self._solids):
            mine = owner == k
            start = self.count
            self.add_particles(pts[mine & (dist <= wl)], "wall", part=name if name.isidentifier() else None)
            if dl:
                self.add_particles(pts[mine & (dist > wl) & (dist <= wl + dl)], "dummy", part=name if name.isidentifier() else None)
            self.solids[name] = (start, self.count)
        filled = solid.ravel().copy()
        for k, (region, below, v, kind) in enumerate(self._fluids):
            inside = np.asarray(region.inside(pts, self.device), bool)
            ins = inside & ~filled
            if below is not None:
                ins &= pts[:, 2] < below
            if not np.any(ins):  # a region that fills nothing is a mistake: say which and why
                label = f"add_fluid region {k} ({type(region).__name__}, bounds {np.round(region.bounds()[0], 6).tolist()} to " \
                        f"{np.round(region.bounds()[1], 6).tolist()} m)"
                if not np.any(inside):
                    why = f"it holds no lattice cell centre at d0 = {d:g} m (thinner than d0, or drawn in other units?)"
                elif below is not None and not np.any(inside & (pts[:, 2] < below)):
                    why = f"all of it lies above below = {below:g} m"
                else:
                    why = "every cell of it is inside a solid or an earlier fluid region"
                raise ValueError(f"{label} adds no water: {why}")
            filled |= ins
            self.add_particles(pts[ins], kind, velocity=v)

    def remove_fluid_near(self, points, distance):
        """Delete water particles closer than ``distance`` (m) to any of ``points`` [M, 3] (m), e.g.
        the water a body placed in a block displaces. Returns the number removed."""
        check_range("distance", distance, 0.0, None, lo_open=True)
        cell = float(distance)
        try:
            pts = np.asarray(points, np.float64).reshape(-1, 3)
        except (TypeError, ValueError):
            raise ConfigError(f"points must be an [M, 3] array of positions (m), got {np.shape(points)}") from None
        if not np.all(np.isfinite(pts)):
            raise ConfigError("points must be finite positions (m): found NaN or inf")
        keys = {}
        for k, key in enumerate(map(tuple, np.floor(pts / cell).astype(np.int64))):
            keys.setdefault(key, []).append(k)
        removed = 0
        fluid = KIND_NAMES["fluid"]
        for c in range(len(self._x)):
            if not np.any(self._kind[c] == fluid):
                continue
            x = self._x[c]
            near = np.zeros(len(x), bool)
            base = np.floor(x / cell).astype(np.int64)
            for i in range(len(x)):
                if self._kind[c][i] != fluid:
                    continue
                b = base[i]
                cand = [k for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                        for k in keys.get((b[0] + dx, b[1] + dy, b[2] + dz), ())]
                if cand and np.min(np.linalg.norm(pts[cand] - x[i], axis=1)) < distance:
                    near[i] = True
            if np.any(near):
                keep = ~near
                for arr in (self._x, self._v, self._kind, self._d, self._rho, self._body, self._rest, self._part):
                    arr[c] = arr[c][keep]
                removed += int(near.sum())
        return removed

    def bounds(self):
        x = np.concatenate(self._x)
        return x.min(axis=0), x.max(axis=0)

    def check_overlaps(self, min_fraction=0.5, device="cpu"):
        """Refuse particles closer than ``min_fraction * (d_i + d_j) / 2`` (overlapping initial
        particles, e.g. a water block placed into a wall) with a ValueError naming the first pair.

        Runs the ``overlap`` kernel over a hash grid on ``device``; ``finalize`` calls it on the
        scene's device, so every scene is checked before a Model is returned.
        """
        if not 0.0 < float(min_fraction) <= 1.0:
            raise ValueError(f"min_fraction = {min_fraction} is out of range: allowed (0, 1]")
        x = np.concatenate(self._x)
        if len(x) == 0:
            return
        d = np.concatenate(self._d).astype(np.float64)
        kind = np.concatenate(self._kind)
        dev = wp.get_device(device)
        n = len(x)
        xa = wp.array(x.astype(np.float32), dtype=wp.vec3, device=dev)
        da = wp.array(d.astype(np.float32), dtype=float, device=dev)
        cnt = wp.array([n], dtype=wp.int32, device=dev)
        hits = wp.zeros(1, dtype=wp.int32, device=dev)
        first = wp.array([n], dtype=wp.int32, device=dev)
        d_max = float(d.max())
        grid = wp.HashGrid(128, 128, 128, device=dev)
        grid.build(xa, max(float(min_fraction) * d_max, 1e-9))
        ops.launch_overlap(dev, n, grid, cnt, min_fraction, d_max, da, xa, hits, first)
        n_hit = int(hits.numpy()[0])
        if n_hit == 0:
            return
        i = int(first.numpy()[0])
        r = np.linalg.norm(x - x[i], axis=1)
        lim = float(min_fraction) * 0.5 * (d + d[i])
        r[i] = np.inf
        j = int(np.argmin(r / lim))  # the partner (float32 rounding aside: the closest relative to its limit)
        names = {v: k for k, v in KIND_NAMES.items()}
        raise ValueError(
            f"initial particles {i} and {j} overlap: distance {r[j]:.3g} m < {lim[j]:.3g} m "
            f"(allowed: at least min_fraction = {min_fraction} x their mean diameter); "
            f"{names.get(int(kind[i]), kind[i])} at {np.round(x[i], 6).tolist()} m, {names.get(int(kind[j]), kind[j])} at "
            f"{np.round(x[j], 6).tolist()} m; {n_hit} particles have an overlapping partner")

    def finalize(self, solver, sound_speed, device, capacity=None, domain_margin=None, require_bodies=True, overlap_fraction=0.5):
        """Build the Model and the initial State on ``device``.

        Every ``rigid`` / ``small_rigid`` particle must belong to a body added with add_body
        (``require_bodies=False`` skips that check, for kernel tests that never run a body stage),
        and no two particles may be closer than ``overlap_fraction`` times their mean diameter
        (:meth:`check_overlaps`; ``overlap_fraction=None`` skips it, for kernel tests on random
        clouds).
        """
        self.build_solids()
        if not self._x:
            raise ValueError("the scene has no particles: add water, solids or bodies")
        x = np.concatenate(self._x)
        if require_bodies:
            kind = np.concatenate(self._kind)
            body = np.concatenate(self._body)
            loose = np.isin(kind, [KIND_NAMES["rigid"], KIND_NAMES["small_rigid"]]) & ((body < 0) | (body >= len(self.bodies)))
            if np.any(loose):
                i = int(np.argmax(loose))
                raise ValueError(f"particle {i} is of a rigid-body kind but belongs to no body (body = {int(body[i])}; "
                                 f"allowed 0..{len(self.bodies) - 1}): add rigid particles with add_body")
        from . import runtime

        wp_device = runtime.init().get_device(device)
        self.memory_estimate = check_device(max(capacity or 0, len(x)), self.d0, wp_device, getattr(solver, "neighbor_list_size", 64),
                                            dims=self._lattice_dims if self._lattice_dims > 1 else 3)
        if overlap_fraction is not None:
            self.check_overlaps(overlap_fraction, device)
        lo, hi = x.min(axis=0), x.max(axis=0)
        margin = domain_margin if domain_margin is not None else 0.25 * float(np.max(hi - lo))
        model = Model(
            device=device,
            kind=np.concatenate(self._kind),
            diameter=np.concatenate(self._d),
            density=np.concatenate(self._rho),
            body=np.concatenate(self._body),
            capacity=capacity or len(x),
            d0=self.d0,
            solver=solver,
            sound_speed=sound_speed,
            domain_lo=lo - margin,
            domain_hi=hi + margin,
            rest=np.concatenate(self._rest),
            body_mass=[b["mass"] for b in self.bodies] or None,
            body_inv_inertia=[b["inv_inertia"] for b in self.bodies] or None,
            body_particles=[b.get("particles", 0) for b in self.bodies] or None,
        )
        model.body_density = np.array([bd["mass"] / bd["volume"] for bd in self.bodies], np.float64)  # kg/m^3, incl. bodies released later
        state = State(model, x, np.concatenate(self._v), body_q=[b["q"] for b in self.bodies] or None,
                      body_v=[b["v"] for b in self.bodies] or None, body_w=[b["w"] for b in self.bodies] or None, body_L=[b["L"] for b in self.bodies] or None)
        return model, state


def _check_layers(wall_layers, dummy_layers):
    """Wall layers: an integer 1..8; dummy layers: an integer 0..8 (ConfigError otherwise)."""
    for nm, val, lo in (("wall_layers", wall_layers, 1), ("dummy_layers", dummy_layers, 0)):
        if isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, np.integer)) or not lo <= val <= 8:
            raise ConfigError(f"{nm} = {val!r} is out of range: allowed integers {lo}..8")


def _box(label, lo, hi):
    """lo, hi as float64 [3] arrays of finite corners with hi > lo on every axis (m)."""
    try:
        a, b = np.asarray(lo, np.float64).reshape(-1), np.asarray(hi, np.float64).reshape(-1)
    except (TypeError, ValueError):
        a = b = np.zeros(0)
    if a.shape != (3,) or b.shape != (3,) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(b > a)):
        raise ConfigError(f"{label}: lo = {lo!r}, hi = {hi!r}: give two corners of three finite coordinates (m) with hi > lo on every axis")
    return a, b
