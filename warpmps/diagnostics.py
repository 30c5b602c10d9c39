"""Diagnostics: quantities sampled at every output interval and written under ``/series/``.

Each diagnostic has a name, SI units, HDF5 attributes, an optional stage added to the solver's step
(for per-step accumulation such as time-averaged probes) and a ``sample(sim)`` that returns a numpy
value at an output time. Sampling launches small kernels and reads back a few numbers; it runs at
output times only, never inside the step.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import ops
from .kernels import probes
from .model import KIND_NAMES
from .solver import Stage

KIND_REMOVED = KIND_NAMES["removed"]


class Diagnostic:
    name = ""
    units = ""
    attrs: dict = {}

    def stage(self, solver):
        """A Stage to add to the step, or None."""
        return None

    def sample(self, sim):
        raise NotImplementedError


class ProbePressure(Diagnostic):
    """Water pressure at fixed points, time-averaged over each output interval (Pa).

    Every step adds dt * p(x_k) (the Shepard average of eq. 7 weights over water particles, at the
    predicted positions where the pressure is computed); a sample is the sum over the interval
    divided by the interval's length. ``depths`` (m, below the still-water surface) is stored as
    an attribute.
    """

    name = "probe_pressure"
    units = "Pa"

    def __init__(self, points, depths):
        self.points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        self.attrs = {"depths": np.asarray(depths, dtype=np.float64), "points": self.points.astype(np.float64),
                      "average": "time average over the output interval preceding each sample"}
        self._arrays = None

    def stage(self, solver):
        m = solver.model
        self.probe_x = wp.array(self.points, dtype=wp.vec3, device=m.device)
        self.probe_sum = wp.zeros(len(self.points), dtype=float, device=m.device)
        self.probe_weight = wp.zeros(len(self.points), dtype=float, device=m.device)
        s = solver.state
        return Stage("probes", lambda: ops.launch_probe_pressure(m, solver.grid, s.particle_count, self.probe_x, s.dt, solver.x_star,
                                                                 solver.p_new, self.probe_sum, self.probe_weight), [probes])

    def state(self):
        return {"sum": self.probe_sum.numpy(), "weight": self.probe_weight.numpy()}

    def load_state(self, st):
        self.probe_sum.assign(wp.array(st["sum"], dtype=float, device=self.probe_sum.device))
        self.probe_weight.assign(wp.array(st["weight"], dtype=float, device=self.probe_weight.device))

    def sample(self, sim):
        tot = self.probe_sum.numpy().astype(np.float64)
        w = self.probe_weight.numpy().astype(np.float64)
        self.probe_sum.zero_()
        self.probe_weight.zero_()
        if np.all(w <= 0):  # the initial sample: instantaneous pressure is zero-filled by design
            return np.zeros(len(tot))
        return tot / np.where(w > 0, w, 1.0)


def _up_axes(gravity):
    g = np.asarray(gravity, dtype=np.float64)
    up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    ex = helper - up * np.dot(helper, up)
    ex /= np.linalg.norm(ex)
    ey = np.cross(up, ex)
    return ex, ey, up


class WaterLevel(Diagnostic):
    """Water depth (m) above bed points, by the volume method of :mod:`warpmps.kernels.gauges`."""

    units = "m"

    def __init__(self, name, bed_points, half_width, top):
        self.name = name
        self.bed_points = np.asarray(bed_points, dtype=np.float32).reshape(-1, 3)
        self.half_width = float(half_width)
        self.top = float(top)
        self.attrs = {"bed_points": self.bed_points.astype(np.float64), "half_width": self.half_width,
                      "method": "water volume in a vertical square prism of side 2*half_width over the bed point, / prism area"}
        self._dev = None

    def sample(self, sim):
        m, s = sim.model, sim.state
        if self._dev is None:
            self._base = wp.array(self.bed_points, dtype=wp.vec3, device=m.device)
            self._sum = wp.zeros(len(self.bed_points), dtype=float, device=m.device)
            self._axes = [wp.vec3(*a) for a in _up_axes(m.solver_config.gravity)]
            self._dev = m.device
        self._sum.zero_()
        ops.launch_gauge_volume(m, s.particle_count, self._base, self.half_width, self.top, self._axes, s.particle_x, self._sum)
        level = self._sum.numpy().astype(np.float64) / (2.0 * self.half_width) ** 2
        return level if len(level) > 1 else level[0]


class FrontPosition(Diagnostic):
    """Surge-front position (m): the largest (x - origin).direction + d/2 over water particles
    within ``band`` (m) of the bed."""

    name = "front_position"
    units = "m"

    def __init__(self, origin, direction, band):
        self.origin = tuple(float(v) for v in origin)
        self.direction = tuple(float(v) for v in direction)
        self.band = float(band)
        self.attrs = {"origin": np.asarray(self.origin), "direction": np.asarray(self.direction), "band": self.band}
        self._front = None

    def sample(self, sim):
        m, s = sim.model, sim.state
        if self._front is None:
            self._front = wp.zeros(1, dtype=float, device=m.device)
            self._up = tuple(_up_axes(m.solver_config.gravity)[2])
        self._front.fill_(-1.0e30)
        ops.launch_front_position(m, s.particle_count, self.origin, self.direction, self._up, self.band, s.particle_x, self._front)
        return float(self._front.numpy()[0])


class FluidMotion:
    """Kinetic energy (J) and largest speed (m/s) of the water: two diagnostics from one pass."""

    def __init__(self):
        self._buf = None
        self._cache = (None, None)

    def _compute(self, sim):
        m, s = sim.model, sim.state
        if self._buf is None:
            self._buf = (wp.zeros(1, dtype=float, device=m.device), wp.zeros(1, dtype=float, device=m.device))
        e, u = self._buf
        e.zero_()
        u.zero_()
        ops.launch_kinetic_energy(m, s.particle_count, s.particle_v, e, u)
        return float(e.numpy()[0]), float(u.numpy()[0])

    def diagnostics(self):
        parent = self

        class _Energy(Diagnostic):
            name, units = "kinetic_energy", "J"

            def sample(self, sim):
                parent._cache = parent._compute(sim)
                return parent._cache[0]

        class _Speed(Diagnostic):
            name, units = "max_speed", "m/s"

            def sample(self, sim):
                return parent._cache[1]

        return [_Energy(), _Speed()]


class SubmergedFraction(Diagnostic):
    """Volume of a body below the free surface over its volume (dimensionless).

    The free-surface level z_s is found by the volume method over the whole tank: the water's
    volume plus the body's volume below z_s fill the tank's horizontal section A up to z_s,
    A z_s = V_water + V_body(z_s), solved by bisection (V_water = sum of the water particles'
    d^3, constant). Each body particle is a cube of side d_i with horizontal faces (its volume
    d_i^3 of eq. 8), so its part below z_s is clip((z_s - (z_i - d_i / 2)) / d_i, 0, 1), and
    V_body(z_s) = sum_i d_i^3 part_i. z is measured along z from the tank's bed ``bed_z`` (gravity
    along -z). The fraction is V_body(z_s) / sum_i d_i^3. Read on the host at output times.
    """

    name = "submerged_fraction"
    units = "1"

    def __init__(self, body, tank_area, bed_z=0.0):
        self.body = int(body)
        self.area = float(tank_area)
        self.bed_z = float(bed_z)
        self.attrs = {"body": self.body, "tank_area": self.area,
                      "method": "A z_s = V_water + V_body(z_s) over the whole tank; body particles as cubes of side d"}

    def sample(self, sim):
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        vol = sim.model.particle_volume.numpy()[:n].astype(np.float64)
        v_water = float(vol[kind == 0].sum())
        sel = sim.model.particle_body.numpy()[:n] == self.body
        z = sim.state.particle_x.numpy()[:n][sel, 2].astype(np.float64) - self.bed_z
        d = sim.model.particle_diameter.numpy()[:n][sel].astype(np.float64)

        def below(level):
            return float(np.sum(d**3 * np.clip((level - (z - 0.5 * d)) / d, 0.0, 1.0)))

        lo, hi = 0.0, (v_water + np.sum(d**3)) / self.area + 1e-9
        for _ in range(60):  # A z - V_water - V_body(z) increases with z
            mid = 0.5 * (lo + hi)
            if self.area * mid - v_water - below(mid) < 0.0:
                lo = mid
            else:
                hi = mid
        return below(0.5 * (lo + hi)) / float(np.sum(d**3))


# ---------------------------------------------------------------------------------------------
# Channel diagnostics (bridge scene); coordinates in the channel frame (x downstream along the
# bed, y across, z normal to the bed), see kernels/channel_gauges.py.


class ChannelLevel(Diagnostic):
    """Water level (m above the local bed) by the column method over a gauge window
    [x_c - length/2, x_c + length/2) x [y0, y1): the mean over d x d columns of the water (and
    submerged log) volume below each column's highest water particle, over the column area."""

    units = "m"

    def __init__(self, name, x_center, length, y0, y1, d):
        self.name = name
        self.d = float(d)
        self.nx = max(1, int(round(length / d)))
        self.ny = max(1, int(round((y1 - y0) / d)))
        self.x0 = float(x_center) - 0.5 * self.nx * self.d
        self.y0 = float(y0)
        self.attrs = {"x_center": float(x_center), "window_length": self.nx * self.d, "y_range": np.array([y0, y0 + self.ny * self.d]),
                      "method": "mean over d x d columns of (water + log volume below the column's highest water particle) / d^2"}
        self._buf = None

    def sample(self, sim):
        m, s = sim.model, sim.state
        if self._buf is None:
            n = self.nx * self.ny
            self._buf = (wp.zeros(n, dtype=float, device=m.device), wp.zeros(n, dtype=float, device=m.device))
        top, fill = self._buf
        ops.launch_column_level(m, s.particle_count, self.x0, self.y0, self.d, self.nx, self.ny, 0.0, s.particle_x, top, fill)
        return float(np.mean(fill.numpy().astype(np.float64)) / self.d**2)


class SectionDischarge(Diagnostic):
    """Discharge (m^3/s) through the section x = x_s: sum of V u_x over the water particles in a
    slab of ``length`` around it, / length."""

    name = "discharge"
    units = "m^3/s"

    def __init__(self, x_s, length, y0, y1):
        self.x_s, self.length, self.y0, self.y1 = float(x_s), float(length), float(y0), float(y1)
        self.attrs = {"x": self.x_s, "slab_length": self.length, "method": "sum of V_j u_j,x over water in the slab / slab length"}
        self._flux = None

    def sample(self, sim):
        m, s = sim.model, sim.state
        if self._flux is None:
            self._flux = wp.zeros(1, dtype=float, device=m.device)
        ops.launch_section_flux(m, s.particle_count, self.x_s, self.length, self.y0, self.y1, s.particle_x, s.particle_v, self._flux)
        return float(self._flux.numpy()[0])


class Froude(Diagnostic):
    """Froude number u / sqrt(g_n h) at a section, u = Q / (B h), from a discharge and a level
    diagnostic sampled just before it (g_n: gravity normal to the bed)."""

    name = "froude"
    units = "1"

    def __init__(self, discharge, level, width, g_normal):
        self.discharge, self.level, self.width, self.g_normal = discharge, level, float(width), float(g_normal)
        self.attrs = {"discharge": discharge.name, "level": level.name}

    def sample(self, sim):
        q = sim.series[self.discharge.name][-1] if len(sim.series[self.discharge.name]) == len(sim.series["time"]) else self.discharge.sample(sim)
        h = sim.series[self.level.name][-1] if len(sim.series[self.level.name]) == len(sim.series["time"]) else self.level.sample(sim)
        h = float(h)
        if h <= 0.0:
            return 0.0
        return float(q) / (self.width * h) / math.sqrt(self.g_normal * h)


class LogsNearDeck:
    """Projected area of log particles within ``length`` upstream of the deck face, on the
    cross-section (y, z) in d x d cells, over the flow section ``flow_area`` (the ratio), and the
    number of logs with a particle in that range: two diagnostics from one pass."""

    def __init__(self, x_face, length, y0, y1, z_top, d, flow_area):
        self.x0, self.x1 = float(x_face) - float(length), float(x_face)
        self.d = float(d)
        self.y0 = float(y0)
        self.ny = int(math.ceil((y1 - y0) / d))
        self.nz = int(math.ceil(z_top / d))
        self.flow_area = float(flow_area)
        self._buf = None
        self._count = 0

    def _compute(self, sim):
        m, s = sim.model, sim.state
        if self._buf is None:
            self._buf = (wp.zeros(self.ny * self.nz, dtype=wp.int32, device=m.device), wp.zeros(max(m.body_count, 1), dtype=wp.int32, device=m.device))
        cells, bodies = self._buf
        ops.launch_projected_area(m, s.particle_count, self.x0, self.x1, self.y0, 0.0, self.d, self.ny, self.nz, s.particle_x, cells, bodies)
        area = float(cells.numpy().sum()) * self.d**2
        self._count = int(bodies.numpy()[: m.body_count].sum())
        return area / self.flow_area

    def diagnostics(self):
        parent = self
        attrs = {"x_range": np.array([self.x0, self.x1]), "flow_area": self.flow_area, "cell": self.d}

        class _Ratio(Diagnostic):
            name, units = "projected_area_ratio", "1"

            def sample(self, sim):
                return parent._compute(sim)

        class _Count(Diagnostic):
            name, units = "logs_in_range", "1"

            def sample(self, sim):
                return parent._count

        r, c = _Ratio(), _Count()
        r.attrs = dict(attrs, method="log particles in the range mark d x d cells of the cross-section; marked area / flow_area")
        c.attrs = dict(attrs, method="logs with at least one particle in the range")
        return [r, c]


class DeckForce(Diagnostic):
    """Force of the water and the logs on the deck (N), [F_horizontal, F_y, F_vertical] in world
    axes (the channel frame rotated back by the bed angle), from the pair forces of
    kernels/deck_force.py at the sample time (instantaneous). ``deck_force_water`` and
    ``deck_force_logs`` hold the two parts."""

    name = "deck_force"
    units = "N"

    def __init__(self, id_lo, id_hi, slope_angle, part="total"):
        self.id_lo, self.id_hi = int(id_lo), int(id_hi)
        c, s = math.cos(slope_angle), math.sin(slope_angle)
        self.e_h = np.array([c, 0.0, s])  # world horizontal, downstream, in channel coordinates
        self.e_v = np.array([-s, 0.0, c])  # world up
        self.part = part
        if part != "total":
            self.name = f"deck_force_{part}"
        self.attrs = {"axes": "world: horizontal downstream, across, vertical up", "instantaneous": 1,
                      "method": "pair forces of deck particles on water (pressure gradient) and logs (contact, no friction)"}
        self._out = None
        self.source = None

    def sample(self, sim):
        if self.source is not None:  # a part read from the total's pass
            f = self.source._last[1 if self.part == "logs" else 0]
            return self._world(f)
        m, s, solver = sim.model, sim.state, sim.solver
        if self._out is None:
            from .solver import contact_params

            self._out = wp.zeros(2, dtype=wp.vec3, device=m.device)
            self._cp = contact_params(m, m.solver_config)
            self._mode = {"standard": 0, "symmetric": 1, "conservative": 2}[m.solver_config.pressure_gradient]
        solver.grid.build(s.particle_x, solver.cell_size)
        ops.launch_deck_force(m, solver.grid, s.particle_count, self._cp, self._mode, self.id_lo, self.id_hi, s.particle_x, s.particle_p,
                              solver.p_min, self._out)
        self._last = self._out.numpy().astype(np.float64)
        return self._world(self._last[0] + self._last[1])

    def _world(self, f):
        return np.array([f @ self.e_h, f[1], f @ self.e_v])

    def parts(self):
        water, logs = DeckForce(self.id_lo, self.id_hi, 0.0, "water"), DeckForce(self.id_lo, self.id_hi, 0.0, "logs")
        for p in (water, logs):
            p.source, p.e_h, p.e_v = self, self.e_h, self.e_v
        return [water, logs]


class ParticleAccounting:
    """Particles added, removed and active (cumulative counts since the start), and the water
    mass balance: M_water(t) - [M_water(0) + m (inflow -> water) - m (water removed)] (kg), which
    is zero when no particle is lost or duplicated."""

    def __init__(self, water_particle_mass):
        self.m = float(water_particle_mass)
        self._cache = None

    def _compute(self, sim):
        from .state import COUNTERS

        c = sim.state.counters.numpy().astype(np.int64)
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        active = int(np.count_nonzero(kind != KIND_REMOVED))
        water = int(np.count_nonzero(kind == 0))
        if not hasattr(self, "_water0"):
            self._water0 = water - int(c[COUNTERS["inflow_to_fluid"]]) + int(c[COUNTERS["fluid_removed"]])
        balance = self.m * (water - (self._water0 + c[COUNTERS["inflow_to_fluid"]] - c[COUNTERS["fluid_removed"]]))
        self._cache = (int(c[COUNTERS["added"]]), int(c[COUNTERS["removed"]]), active, float(water * self.m), float(balance))
        return self._cache

    def state(self):
        return {"water0": np.array([getattr(self, "_water0", -1)])}

    def load_state(self, st):
        if "water0" in st and int(st["water0"][0]) >= 0:
            self._water0 = int(st["water0"][0])

    def diagnostics(self):
        parent = self
        specs = [("particles_added", "1", 0, "particles created since the start (inflow and log feeder)"),
                 ("particles_removed", "1", 1, "particles removed by the outflow since the start"),
                 ("particles_active", "1", 2, "particles in the simulation (all kinds)"),
                 ("water_mass", "kg", 3, "mass of the water particles"),
                 ("mass_balance", "kg", 4, "M_water(t) - (M_water(0) + inflow - outflow), zero when nothing is lost")]
        out = []
        for k, (name, units, idx, doc) in enumerate(specs):
            d = Diagnostic()
            d.name, d.units, d.attrs = name, units, {"meaning": doc}

            def sample(sim, idx=idx, first=(k == 0)):
                if first or parent._cache is None:
                    parent._compute(sim)
                return parent._cache[idx]

            d.sample = sample
            if k == 0:
                d.state, d.load_state = parent.state, parent.load_state
            out.append(d)
        return out
