"""Scene stages that add or remove particles, run after the commit of each step (on the device,
inside the captured step): the soluble-moving-wall inflow, the outflow and the log feeder.

Each is a small object with ``stage(solver) -> Stage``; a scene lists the ones it needs in
``Setup.post_stages`` and a scene without inflow, outflow or logs to feed has none of them. All
three keep the step's neighbour list valid (``Stage.keeps_neighbor_list``): the inflow and the
feeder mark it stale when they convert or append particles, and what the outflow removes is
parked far below the domain, where a list entry fails the distance test of every pair pass. So
scenes with emitters keep lazy neighbour-list rebuilds.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import ops
from .kernels import feeder, inflow, outflow
from .model import KIND_NAMES
from .solver import Stage

EMITTER_READS = ("guard_key", "dt", "particle_count", "particle_x", "particle_v", "particle_p", "particle_n", "counters")
"""What an emitter stage reads: the committed state, the guard key (no emission after a trip)."""
EMITTER_WRITES = ("guard_key", "particle_count", "particle_x", "particle_v", "particle_p", "particle_n", "counters")


class Inflow:
    """Soluble moving wall (kernels/inflow.py): the scene's ``inflow`` particles move at
    ``velocity`` (m/s, a vector (ux, uy, uz) with ux > 0: they flow along +x); those crossing
    x = release_x (m) become water and are replaced one ``buffer_length`` (m) upstream."""

    def __init__(self, release_x, buffer_length, velocity):
        from .config import ConfigError, check_range, check_vector

        check_range("Inflow release_x", release_x)
        check_range("Inflow buffer_length", buffer_length, 0.0, None, lo_open=True)
        note = "(ux, uy, uz) with ux > 0: the buffer moves along +x, across x = release_x"
        u = check_vector("Inflow velocity", velocity, unit="m/s", note=note)
        if not u[0] > 0.0:
            raise ConfigError(f"Inflow velocity = {velocity!r}: {note}")
        self.release_x = float(release_x)
        self.buffer_length = float(buffer_length)
        self.velocity = tuple(u.tolist())

    def stage(self, solver):
        m, s = solver.model, solver.state
        count_before = wp.zeros(1, dtype=wp.int32, device=m.device)  # this solver's own (a batch reuses the member's Inflow)
        key = solver.buffers.guard_key
        stale = solver.neighbors.stale
        return Stage("inflow", lambda: ops.launch_inflow(m, s, key, count_before, self.release_x, self.buffer_length,
                                                         self.velocity, stale), [inflow], reads=EMITTER_READS, writes=EMITTER_WRITES + ("neighbors",),
                     keeps_neighbor_list=True)


class Outflow:
    """Removal (kernels/outflow.py) of water particles and whole logs past x_out (m) that have
    fallen below z_out (m), or have gone past x_far or upstream of x_back, outside
    y_lo <= y <= y_hi or below z_floor (m)."""

    def __init__(self, x_out, z_out, x_far=None, x_back=None, y_lo=None, y_hi=None, z_floor=None):
        from .config import check_range

        for nm, v in (("x_out", x_out), ("z_out", z_out), ("x_far", x_far), ("x_back", x_back), ("y_lo", y_lo), ("y_hi", y_hi),
                      ("z_floor", z_floor)):
            if v is not None or nm in ("x_out", "z_out"):  # the others are optional
                check_range(f"Outflow {nm}", v)
        self.x_out, self.z_out = float(x_out), float(z_out)
        self.x_far = float(x_far) if x_far is not None else 1.0e30
        self.x_back = float(x_back) if x_back is not None else -1.0e30
        self.y_lo = float(y_lo) if y_lo is not None else -1.0e30
        self.y_hi = float(y_hi) if y_hi is not None else 1.0e30
        self.z_floor = float(z_floor) if z_floor is not None else -1.0e30

    def stage(self, solver):
        m, s = solver.model, solver.state
        key = solver.buffers.guard_key
        return Stage("outflow", lambda: ops.launch_outflow(m, s, key, self.x_out, self.z_out, self.x_far, self.x_back,
                                                           self.y_lo, self.y_hi, self.z_floor), [outflow], reads=EMITTER_READS, writes=EMITTER_WRITES,
                     keeps_neighbor_list=True)


class LogFeeder:
    """Releases body k at release_time[k] (s) with the pose release_q[k] (centre of mass (m) and
    quaternion x, y, z, w) and velocity release_v[k] (m/s), its particles from ``shape``
    (kernels/feeder.py). The bodies exist in the model from the start, with no particle until
    released. A release waits while another body is in the log's footprint, and is lifted by
    how far the water there stands above ``surface_ref`` (m; None: never lifted)."""

    def __init__(self, shape, release_time, release_q, release_v, surface_ref=None, names=None):
        from .bodies import body_mass_properties

        self.shape = shape
        _, com, _, _ = body_mass_properties(shape)
        self.rest = (shape.points - com).astype(np.float32)
        self.kinds = np.array([KIND_NAMES[str(k)] for k in shape.kinds], np.int32)
        self.diameters = shape.diameters.astype(np.float32)
        self.release_time = np.asarray(release_time, np.float64)
        self.release_q = np.asarray(release_q, np.float32).reshape(-1, 7)
        self.release_v = np.asarray(release_v, np.float32).reshape(-1, 3)
        self.surface_ref = 1.0e30 if surface_ref is None else float(surface_ref)
        # footprint half-extents (x, y) of each log at its release pose, and the depth of its lowest
        # particle below the centre of mass (z), each grown by one particle diameter
        from .bodies import quat_to_matrix

        ext = []
        dmax = float(np.max(self.diameters))
        for q in self.release_q.astype(np.float64):
            r = self.rest.astype(np.float64) @ quat_to_matrix(q[3:] / np.linalg.norm(q[3:])).T
            ext.append([np.abs(r[:, 0]).max() + dmax, np.abs(r[:, 1]).max() + dmax, -r[:, 2].min() + dmax])
        self.release_extent = np.asarray(ext, np.float32).reshape(-1, 3)
        order = np.argsort(self.release_time, kind="stable")
        if np.any(order != np.arange(len(order))):
            raise ValueError("release_time must be sorted (s): the feeder releases bodies in index order")

        self.names = list(names) if names is not None else [f"log_{k:03d}" for k in range(len(self.release_time))]
        if len(self.names) != len(self.release_time):
            raise ValueError(f"names: {len(self.names)} given for {len(self.release_time)} bodies")

    def register(self, builder):
        """Add the feeder's bodies to the scene (no particles until released): they must be the
        scene's first bodies, 0..K-1, which the feeder releases in order (SceneBuilder.add_emitter
        calls this)."""
        from .bodies import body_mass_properties

        if builder.bodies:
            raise ValueError(f"add the LogFeeder before any other body: it releases bodies 0..{len(self.names) - 1} in order, "
                             f"and the scene has {len(builder.bodies)} already")
        mass, com, inv_inertia, _ = body_mass_properties(self.shape)
        volume = float(np.sum(self.shape.diameters**3))
        for k, name in enumerate(self.names):
            builder.bodies.append({"mass": mass, "inv_inertia": inv_inertia, "q": self.release_q[k].astype(np.float64),
                                   "v": self.release_v[k].astype(np.float64), "w": np.zeros(3), "L": np.zeros(3), "name": name,
                                   "volume": volume, "particles": len(self.kinds)})
        if builder.body_shapes is None:
            builder.body_shapes = [(self.rest.astype(np.float64), self.diameters.astype(np.float64))] * len(self.names)

    @property
    def particles_per_body(self):
        return len(self.kinds)

    def stage(self, solver):
        return feeder_stage(solver, [self], [0])

    def same_kind(self, other):
        """Whether ``other`` feeds logs of the same shape and density from the same surface
        reference (what the members of a batch must share; their schedules may differ). Returns
        the name of the first difference, or None."""
        if not (np.array_equal(self.rest, other.rest) and np.array_equal(self.kinds, other.kinds)
                and np.array_equal(self.diameters, other.diameters)):
            return "the log shape"
        if float(self.shape.density) != float(other.shape.density):
            return "the log density"
        if self.surface_ref != other.surface_ref:
            return "the feeder's surface_ref"
        return None


def feeder_stage(solver, feeders, body_bases):
    """The feeder's Stage for the members of a batch (one LogFeeder each, of the same_kind; member
    m's logs are its bodies body_bases[m] + k), or for one simulation ([feeder], [0])."""
    m, s = solver.model, solver.state
    dev = m.device
    first = feeders[0]
    ends = np.cumsum([len(f.release_time) for f in feeders]).astype(np.int32)
    a = dict(
        release_base=wp.array(np.concatenate([[0], ends[:-1]]).astype(np.int32), dtype=wp.int32, device=dev),
        release_end=wp.array(ends, dtype=wp.int32, device=dev),
        body_base=wp.array(np.asarray(body_bases, np.int32), dtype=wp.int32, device=dev),
        release_time=wp.array(np.concatenate([f.release_time for f in feeders]), dtype=wp.float64, device=dev),
        release_q=wp.array(np.concatenate([f.release_q for f in feeders]), dtype=wp.transform, device=dev),
        release_v=wp.array(np.concatenate([f.release_v for f in feeders]), dtype=wp.vec3, device=dev),
        release_extent=wp.array(np.concatenate([f.release_extent for f in feeders]), dtype=wp.vec3, device=dev),
        template_kind=wp.array(first.kinds, dtype=wp.int32, device=dev),
        template_diameter=wp.array(first.diameters, dtype=float, device=dev),
        template_rest=wp.array(first.rest, dtype=wp.vec3, device=dev),
        feed=wp.zeros(4 * len(feeders), dtype=wp.int32, device=dev),
        probe_top=wp.zeros(len(feeders), dtype=float, device=dev),
        probe_blocked=wp.zeros(len(feeders), dtype=wp.int32, device=dev),
    )
    key = solver.buffers.guard_key
    stale = solver.neighbors.stale
    return Stage("feeder", lambda: ops.launch_feeder(m, s, key, a["release_base"], a["release_end"], a["body_base"], a["release_time"], a["release_q"],
                                                     a["release_v"], a["release_extent"], first.surface_ref, a["template_kind"],
                                                     a["template_diameter"], a["template_rest"], float(first.shape.density), a["probe_top"],
                                                     a["probe_blocked"], a["feed"], stale), [feeder], reads=EMITTER_READS + ("time",),
                 writes=EMITTER_WRITES + ("body_q", "body_v", "body_w", "body_L", "neighbors"), keeps_neighbor_list=True)
