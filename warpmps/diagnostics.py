"""Diagnostics: quantities sampled at every output interval and written under ``/series/``.

Each diagnostic has a name, SI units, HDF5 attributes, an optional stage added to the solver's step
(for per-step accumulation such as time-averaged probes) and a ``sample(sim)`` that returns a numpy
value at an output time. Sampling launches small kernels and reads back a few numbers; it runs at
output times only, never inside the step.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import ops
from .kernels import probes
from .solver import Stage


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
