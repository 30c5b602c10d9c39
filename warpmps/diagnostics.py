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
from .config import ConfigError, check_range, check_vector
from .kernels import channel_gauges, deck_force, gauges, probes
from .model import KIND_NAMES
from .solver import Stage

KIND_REMOVED = KIND_NAMES["removed"]


class Diagnostic:
    name = ""
    units = ""
    attrs: dict = {}
    modules: tuple = ()
    """The kernel modules (Python modules of warpmps.kernels) its stage and sample launch: the
    Simulation compiles them with the step's, in parallel, before the run."""

    def stage(self, solver):
        """A Stage to add to the step, or None."""
        return None

    @property
    def sums_in_steps(self):
        """Whether the diagnostic adds a stage that sums during the steps (a batch, which samples
        its members at output times only, cannot run it)."""
        return type(self).stage is not Diagnostic.stage

    def sample(self, sim):
        raise NotImplementedError


def _points(label, value, allow_empty=False):
    """value as a float array [K, 3] of finite coordinates (m); ConfigError naming label otherwise."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{label} = {value!r}: give points as (x, y, z) coordinates (m)") from None
    if (a.size == 0 and not allow_empty) or a.size % 3 or not np.all(np.isfinite(a)):
        raise ConfigError(f"{label} = {value!r}: give one or more points of three finite coordinates (m)")
    return a.reshape(-1, 3)


def _series_name(label, name):
    """A series name: a non-empty str without '/' (it names an HDF5 dataset of the run file)."""
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(f"{label} name = {name!r}: give the series a name (text, without '/')")


class ProbePressure(Diagnostic):
    """Water pressure at fixed points, time-averaged over each output interval (Pa).

    Every step adds dt * p(x_k), a Shepard average over water particles at the predicted positions
    where the pressure is computed (:mod:`warpmps.kernels.probes`); a sample is the sum over the
    interval divided by the interval's length. ``depths`` (m, below the still-water surface) is
    stored as an attribute.

    ``radius`` (m): None for the MPS weight of eq. 7 within r_e, which the nearest particle
    dominates (it is singular at r = 0); a length > 0 for a sensor of that radius, the Wendland C2
    weight, which averages over every particle within it (docs/validation.md, "Hydrostatic").
    The series records the choice in its attributes ``weight`` (in words) and ``radius`` (m; 0
    for eq. 7's weight).
    """

    name = "probe_pressure"
    modules = (probes, gauges)
    units = "Pa"

    def __init__(self, points, depths, radius=None):
        if radius is not None:
            check_range("radius", radius, 0.0, None, lo_open=True)
        points = _points("ProbePressure points", points, allow_empty=True)  # none: a case's probes switched off
        try:
            depths = np.asarray(depths, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError(f"ProbePressure depths = {depths!r}: give one depth (m) per point") from None
        if len(depths) != len(points) or not np.all(np.isfinite(depths)):
            raise ConfigError(f"ProbePressure depths = {depths.tolist()!r}: give one finite depth (m) per point ({len(points)} points)")
        self.points = points.astype(np.float32)
        self.radius = 0.0 if radius is None else float(radius)
        weight = "MPS weight (eq. 7) within r_e" if radius is None else f"Wendland C2 weight, support radius {self.radius:g} m"
        self.attrs = {"depths": np.asarray(depths, dtype=np.float64), "points": self.points.astype(np.float64),
                      "average": "time average over the output interval preceding each sample", "weight": weight,
                      "radius": self.radius}
        self._arrays = None

    def stage(self, solver):
        m = solver.model
        self.probe_x = wp.array(self.points, dtype=wp.vec3, device=m.device)
        self.probe_sum = wp.zeros(len(self.points), dtype=float, device=m.device)
        self.probe_weight = wp.zeros(len(self.points), dtype=float, device=m.device)
        s = solver.state
        b = solver.buffers
        return Stage("probes", lambda: ops.launch_probe_pressure(m, solver.grid, s.particle_count, self.probe_x, s.dt, b.particle_x_star,
                                                                 b.particle_p_new, self.probe_sum, self.probe_weight, b.grid_slack_star,
                                                                 self.radius), [probes],
                     reads=("grid:particle_x", "grid_slack_star", "dt", "particle_x_star", "particle_p_new"))

    def state(self):
        return {"sum": self.probe_sum.numpy().copy(), "weight": self.probe_weight.numpy().copy()}  # copies: on the CPU numpy() is a view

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
    modules = (gauges,)

    def __init__(self, name, bed_points, half_width, top):
        _series_name("WaterLevel", name)
        check_range("WaterLevel half_width", half_width, 0.0, None, lo_open=True)
        check_range("WaterLevel top", top, 0.0, None, lo_open=True)
        self.name = name
        self.bed_points = _points("WaterLevel bed_points", bed_points).astype(np.float32)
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
    modules = (gauges,)
    units = "m"

    def __init__(self, origin, direction, band):
        self.origin = tuple(check_vector("FrontPosition origin", origin).tolist())
        self.direction = tuple(check_vector("FrontPosition direction", direction, unit="direction", nonzero=True).tolist())
        check_range("FrontPosition band", band, 0.0, None, lo_open=True)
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
            modules = (gauges,)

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
    modules = (channel_gauges,)

    def __init__(self, name, x_center, length, y0, y1, d):
        _series_name("ChannelLevel", name)
        check_range("ChannelLevel d", d, 0.0, None, lo_open=True)
        check_range("ChannelLevel length", length, 0.0, None, lo_open=True)
        check_range("ChannelLevel x_center", x_center)
        check_range("ChannelLevel y0", y0)
        check_range("ChannelLevel y1", y1, y0, None, lo_open=True, set_by="above y0")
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
    modules = (channel_gauges,)
    units = "m^3/s"

    def __init__(self, x_s, length, y0, y1):
        check_range("SectionDischarge x_s", x_s)
        check_range("SectionDischarge length", length, 0.0, None, lo_open=True)
        check_range("SectionDischarge y0", y0)
        check_range("SectionDischarge y1", y1, y0, None, lo_open=True, set_by="above y0")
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


class Blockage:
    """Blockage of a cross-section by floating bodies: the projected area of rigid-body particles
    (kind ``rigid``) with x in [section_x - length, section_x) (m), i.e. within ``length``
    upstream of the section x = section_x, on the cross-section y0 <= y < y1, 0 <= z < z_top (m)
    marked in ``cell`` x ``cell`` cells (m), over the flow section ``flow_area`` (m^2): series
    ``ratio_name`` (1); and the number of bodies with a particle in that range: series
    ``count_name`` (1). Two diagnostics from one pass; a scene adds the object itself
    (``builder.add_diagnostic(blockage)`` expands it) or ``*blockage.series()``."""

    def __init__(self, section_x, length, y0, y1, z_top, cell, flow_area, ratio_name="projected_area_ratio", count_name="logs_in_range"):
        self.x0, self.x1 = float(section_x) - float(length), float(section_x)
        self.d = float(cell)
        self.y0 = float(y0)
        self.ny = int(math.ceil((y1 - y0) / cell))
        self.nz = int(math.ceil(z_top / cell))
        self.flow_area = float(flow_area)
        self.ratio_name, self.count_name = str(ratio_name), str(count_name)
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
        """[ratio (1), count (1)]: the ratio's pass also counts, so the count follows it in the list."""
        parent = self
        attrs = {"x_range": np.array([self.x0, self.x1]), "flow_area": self.flow_area, "cell": self.d}

        class _Ratio(Diagnostic):
            name, units = parent.ratio_name, "1"
            modules = (channel_gauges,)

            def sample(self, sim):
                return parent._compute(sim)

        class _Count(Diagnostic):
            name, units = parent.count_name, "1"

            def sample(self, sim):
                return parent._count

        r, c = _Ratio(), _Count()
        r.attrs = dict(attrs, method="log particles in the range mark d x d cells of the cross-section; marked area / flow_area")
        c.attrs = dict(attrs, method="logs with at least one particle in the range")
        return [r, c]

    def series(self):
        """The same list as :meth:`diagnostics` (for ``builder.add_diagnostic(*blockage.series())``)."""
        return self.diagnostics()


class LogsNearDeck(Blockage):
    """:class:`Blockage` of the bridge: the logs within ``length`` upstream of the deck face
    x = x_face, in d x d cells; series ``projected_area_ratio`` and ``logs_in_range``."""

    def __init__(self, x_face, length, y0, y1, z_top, d, flow_area):
        super().__init__(x_face, length, y0, y1, z_top, d, flow_area)


_GRADIENT_MODES = {"standard": 0, "symmetric": 1, "conservative": 2}


class _SolidForcePass:
    """One kernel pass (kernels/deck_force.py) shared by a SolidForce and its companion series.

    ``get(consumer, sim)`` returns the last pass's [4, 3] float64 (water force, bodies' force (N),
    water moment, bodies' moment (N m), model frame) and launches a new pass when ``consumer`` has
    read the last one already: at each sample time the first of the group to be sampled launches
    it, the others read it, whatever their order in the diagnostics list."""

    def __init__(self, solid, moment_about, average="instant"):
        self.solid = solid
        self.ids = None if isinstance(solid, str) else solid
        self.ref = tuple(float(v) for v in moment_about)
        self.average = average
        self._out = None
        self._last = None
        self._count = 0  # passes launched (instant) or intervals read (interval)
        self._seen = {}  # id(consumer) -> the pass it read last
        self._sum = None  # interval: sum of dt F [4] and of dt [1] since the last sample (device)
        self._checked = False  # the ids were checked against the scene (resolve)

    def resolve(self, sim):
        if self.ids is None:
            solids = getattr(sim, "solids", None) or {}
            if self.solid not in solids:
                raise ValueError(f"SolidForce: solid {self.solid!r} is not in this scene: named solids are "
                                 f"{', '.join(map(repr, solids)) or 'none'}")
            lo, hi = solids[self.solid]
            self.ids = (int(lo), int(hi))
        if not self._checked:
            self._check_ids(sim)
        return self.ids

    def _check_ids(self, sim):
        """Once, at the first sample (before any step): the ids hold particles of this scene, and
        not only water; else every sample would be a force of 0 on nothing."""
        from .model import KIND_NAMES

        lo, hi = self.ids
        m, s = sim.model, sim.state
        n = int(s.particle_count.numpy()[0])
        pid, kind = m.particle_id.numpy()[:n], m.particle_kind.numpy()[:n]
        inside = (pid >= lo) & (pid < hi)
        label = f"solid {self.solid!r} (ids {lo}..{hi})" if isinstance(self.solid, str) else f"ids ({lo}, {hi})"
        if not np.any(inside):
            top = int(pid.max()) + 1 if n else 0
            raise ValueError(f"SolidForce: {label} hold no particle of this scene (its ids are 0..{top - 1}; allowed "
                             f"0 <= id_lo < id_hi <= {top})")
        water = {KIND_NAMES[k] for k in ("fluid", "inflow", "removed")}
        if np.all(np.isin(kind[inside], list(water))):
            raise ValueError(f"SolidForce: {label} are water particles only: the force is on a solid (wall or body particles)")
        self._checked = True

    def get(self, consumer, sim):
        key = id(consumer)
        if self._last is None or self._seen.get(key) == self._count:
            self._launch(sim)
        self._seen[key] = self._count
        return self._last

    def _setup(self, m):
        from .terms.contact import contact_params

        self._cp = contact_params(m, m.solver_config)
        self._mode = _GRADIENT_MODES[m.solver_config.pressure_gradient]

    def stage(self, solver, label):
        """interval: the step's stage (named ``label``) adding dt F of the step's pair forces (at x*, with p(n*); the
        logs' contact at x* too)."""
        m, s, b = solver.model, solver.state, solver.buffers
        self._setup(m)
        self._sum = wp.zeros(4, dtype=wp.vec3, device=m.device)
        self._weight = wp.zeros(1, dtype=float, device=m.device)
        standard = m.solver_config.pressure_gradient == "standard"

        def accumulate():
            if self.ids is None:
                raise RuntimeError(f"SolidForce {self.solid!r}: the solid's ids are resolved at the first sample; "
                                   "step the solver through a Simulation, which samples before its first step")
            p_hat = b.particle_p_hat if standard else b.particle_p_new
            ops.launch_deck_force(m, solver.grid, s.particle_count, self._cp, self._mode, self.ids[0], self.ids[1], b.particle_x_star,
                                  b.particle_p_new, p_hat, self._sum, ref=self.ref, grid_slack=b.grid_slack_star, scale=s.dt,
                                  weight=self._weight)

        reads = ("grid:particle_x", "grid_slack_star", "dt", "particle_x_star", "particle_p_new") + (("particle_p_hat",) if standard else ())
        return Stage(label, accumulate, [deck_force], reads=reads)

    def _collect(self, sim):
        """interval: the mean since the last sample, sum dt F / sum dt (zero before any step); resets the sums."""
        self.resolve(sim)
        tot = self._sum.numpy().astype(np.float64)
        w = float(self._weight.numpy()[0])
        self._sum.zero_()
        self._weight.zero_()
        self._last = tot / w if w > 0.0 else np.zeros_like(tot)
        self._count += 1

    def state(self):
        if self._sum is None:
            return {}
        return {"sum": self._sum.numpy().copy(), "weight": self._weight.numpy().copy()}  # copies: on the CPU numpy() is a view

    def load_state(self, st):
        if self._sum is not None and "sum" in st:
            self._sum.assign(wp.array(st["sum"], dtype=wp.vec3, device=self._sum.device))
            self._weight.assign(wp.array(st["weight"], dtype=float, device=self._weight.device))

    def _launch(self, sim):
        if self.average == "interval":
            if self._sum is None:
                raise RuntimeError("SolidForce(average='interval'): its stage is not in this simulation's step")
            return self._collect(sim)
        m, s, solver = sim.model, sim.state, sim.solver
        id_lo, id_hi = self.resolve(sim)
        if self._out is None:
            self._setup(m)
            self._out = wp.zeros(4, dtype=wp.vec3, device=m.device)
        solver.build_grid(s.particle_x)
        p_hat = solver.buffers.get("particle_p_hat", s.particle_p)  # read in the standard gradient's mode only
        ops.launch_deck_force(m, solver.grid, s.particle_count, self._cp, self._mode, id_lo, id_hi, s.particle_x, s.particle_p,
                              p_hat, self._out, ref=self.ref)
        self._last = self._out.numpy().astype(np.float64)
        self._count += 1


class _SolidForceSeries(Diagnostic):
    """A companion series of a :class:`SolidForce` (moment, water part, bodies' part), read from
    the shared pass: ``rows`` of the pass's [4, 3] output summed, in the parent's world axes."""

    def __init__(self, parent, name, units, rows, attrs):
        self.parent, self.name, self.units, self.rows, self.attrs = parent, name, units, rows, attrs

    def sample(self, sim):
        last = self.parent._pass.get(self, sim)
        return self.parent._world(sum(last[k] for k in self.rows))


class SolidForce(Diagnostic):
    """Force (N) and moment (N m) of the water and the bodies (logs) on a solid, named at build time.

    Args:
        solid: a named solid's name (str): its particle ids ``sim.solids[name]`` = (id_lo, id_hi)
            are looked up at the first sample (ValueError naming the known solids if it is not
            there); or an explicit ``(id_lo, id_hi)`` of particle ids (the solid is the particles
            with ids in [id_lo, id_hi)).
        name: the series name; default ``force_<solid>`` for a named solid, ``force_<lo>_<hi>``
            for an id range.
        slope_angle (rad): the bed angle of a channel frame (x down the slope, z normal to the
            bed): the results are rotated back to world axes; 0: plain x, y, z.
        moment_about (m): the moment's reference point, in the model (channel) frame.
        parts: whether :meth:`series` includes the water's and the bodies' parts.
        average: ``"instant"`` (the default): the forces at the sample time, from the state
            (x(t), p) after the step; ``"interval"``: the time average over the output interval
            before each sample (since the last sample: a run ending between output times starts
            the next interval there), sum dt F / sum dt, of the water's pressure-gradient pair
            forces of each step (at the predicted positions x*, with p(n*), as the step applies
            them) and the logs' contact pressure, evaluated at x* too (the step's contact uses
            x(t + dt), a dt^2 a apart): a box filter as wide as the output interval, which keeps
            a short impact's impulse but not its peak. It
            adds a stage to the step: one pass over the water and body particles (about the cost
            of the number-density pass) per force; a batch cannot run it.

    Series (all [3] in world axes: horizontal downstream, across, vertical up; at the sample time
    with ``average="instant"``, averaged over the interval before it with ``"interval"``; from the
    pair forces of kernels/deck_force.py: the water's pressure-gradient pair forces and the bodies'
    normal contact forces, friction and viscosity left out):

        ``{name}`` (N): F = F_water + F_logs, the force on the solid.
        ``{name}_moment`` (N m): M = sum over pair forces F_ij on solid particle j of
            (x_j - moment_about) x F_ij, water and bodies.
        ``{name}_water``, ``{name}_logs`` (N): the two parts of F.

    One kernel pass per sample time is shared by all of them. The object is itself the force
    series; a scene adds all of them with ``builder.add_diagnostic(*force.series())`` (``series()``
    is ``[self, moment] + [water, logs]`` with parts, as ``diagnostics()``; add_diagnostic does
    not expand an object that has ``sample``).
    """

    modules = (deck_force,)

    units = "N"

    def __init__(self, solid, name=None, slope_angle=0.0, moment_about=(0.0, 0.0, 0.0), parts=True, average="instant"):
        if average not in ("instant", "interval"):
            raise ValueError(f"SolidForce: average = {average!r}: choose 'instant' (the force at each sample time) or "
                             "'interval' (its time average over the output interval)")
        if isinstance(solid, str):
            if not solid:
                raise ValueError("SolidForce: solid = '': give a solid's name or (id_lo, id_hi)")
            label = solid
        else:
            try:
                lo, hi = (int(v) for v in solid)
            except (TypeError, ValueError):
                raise ValueError(f"SolidForce: solid = {solid!r}: give a solid's name (str) or (id_lo, id_hi) particle ids") from None
            if not 0 <= lo < hi:
                raise ValueError(f"SolidForce: solid ids ({lo}, {hi}): allowed 0 <= id_lo < id_hi (an empty range is no solid)")
            solid, label = (lo, hi), f"{lo}_{hi}"
        ref = check_vector("SolidForce moment_about", moment_about)
        if not math.isfinite(float(slope_angle)):
            raise ValueError(f"SolidForce: slope_angle = {slope_angle!r} must be finite (rad)")
        if name is not None:
            _series_name("SolidForce", name)  # '/' would make nested HDF5 groups of the run file's series
        self.name = str(name) if name is not None else f"force_{label}"
        self._base = self.name  # the companions' prefix
        if "/" in self.name:
            raise ValueError(f"SolidForce: solid = {label!r} makes the series name {self.name!r}: give name= without '/'")
        self.solid = solid
        self.slope_angle = float(slope_angle)
        self.moment_about = tuple(ref.tolist())
        self.with_parts = bool(parts)
        c, s = math.cos(slope_angle), math.sin(slope_angle)
        self.e_h = np.array([c, 0.0, s])  # world horizontal, downstream, in channel coordinates
        self.e_v = np.array([-s, 0.0, c])  # world up
        self.average = average
        self._pass = _SolidForcePass(solid, self.moment_about, average)
        what = {"solid": solid} if isinstance(solid, str) else {"particle_ids": np.array(solid)}
        filt = ({"instantaneous": 1, "filter": "none: the force at the sample time"} if average == "instant" else
                {"instantaneous": 0, "filter": "time average (box) over the output interval before each sample, of every step's pair forces"})
        self.attrs = dict(what, axes="world: horizontal downstream, across, vertical up", **filt,
                          method="pair forces of the solid's particles on water (pressure gradient) and bodies (contact, no friction)")
        self._series = None

    def stage(self, solver):
        return self._pass.stage(solver, f"sum_{self.name}") if self.average == "interval" else None

    @property
    def sums_in_steps(self):
        return self.average == "interval"

    def state(self):
        return self._pass.state()

    def load_state(self, st):
        self._pass.load_state(st)

    @property
    def ids(self):
        """(id_lo, id_hi) of the solid's particles (None for a named solid before the first sample)."""
        return self._pass.ids

    def sample(self, sim):
        last = self._pass.get(self, sim)
        return self._world(last[0] + last[1])

    def _world(self, f):
        return np.array([f @ self.e_h, f[1], f @ self.e_v])

    def _companions(self):
        if self._series is None:
            a = self.attrs
            self._series = {
                "moment": _SolidForceSeries(self, f"{self._base}_moment", "N m", (2, 3),
                                            dict(a, moment_about=np.array(self.moment_about), moment_about_frame="model (channel) frame")),
                "water": _SolidForceSeries(self, f"{self._base}_water", "N", (0,), dict(a)),
                "logs": _SolidForceSeries(self, f"{self._base}_logs", "N", (1,), dict(a)),
            }
        return self._series

    def diagnostics(self):
        """[self (force, N), moment (N m), water part (N), logs part (N)]."""
        c = self._companions()
        return [self, c["moment"], c["water"], c["logs"]]

    def series(self):
        """The series a scene adds: ``builder.add_diagnostic(*force.series())``: [force, moment]
        and, with ``parts``, [water part, logs part]."""
        c = self._companions()
        return [self, c["moment"]] + ([c["water"], c["logs"]] if self.with_parts else [])


class DeckForce(SolidForce):
    """Force of the water and the logs on the deck (N), [F_horizontal, F_y, F_vertical] in world
    axes (the channel frame rotated back by the bed angle), from the pair forces of
    kernels/deck_force.py at the sample time (instantaneous; ``average="interval"``: their time
    average over the output interval, as :class:`SolidForce`): a :class:`SolidForce` of the
    particles with ids in [id_lo, id_hi), series ``deck_force``; ``part`` = "water" or "logs"
    samples that part alone (series ``deck_force_water`` / ``deck_force_logs``), and
    :meth:`parts` gives the two parts read from this object's pass."""

    def __init__(self, id_lo, id_hi, slope_angle, part="total", average="instant"):
        if part not in ("total", "water", "logs"):
            raise ValueError(f"DeckForce: part = {part!r}: choose total, water or logs")
        super().__init__((id_lo, id_hi), name="deck_force", slope_angle=slope_angle, average=average)
        self.id_lo, self.id_hi = int(id_lo), int(id_hi)
        self.part = part
        self.attrs = {"axes": "world: horizontal downstream, across, vertical up", "instantaneous": self.attrs["instantaneous"],
                      "filter": self.attrs["filter"],
                      "method": "pair forces of deck particles on water (pressure gradient) and logs (contact, no friction)"}
        if part != "total":
            self.name = f"deck_force_{part}"

    def sample(self, sim):
        if self.part == "total":
            return super().sample(sim)
        last = self._pass.get(self, sim)
        return self._world(last[1 if self.part == "logs" else 0])

    def parts(self):
        """[water part, logs part] (series ``deck_force_water``, ``deck_force_logs``, N)."""
        c = self._companions()
        return [c["water"], c["logs"]]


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
                 ("particles_removed", "1", 1, "particles removed (by the outflow, and as escaped water) since the start"),
                 ("particles_active", "1", 2, "particles in the simulation (all kinds)"),
                 ("water_mass", "kg", 3, "mass of the water particles"),
                 ("mass_balance", "kg", 4, "M_water(t) - (M_water(0) + inflow - water removed by the outflow or as escaped), zero when nothing is lost")]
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


class Escapes:
    """Water particles removed as escapes (``on_escape = "remove"``, see kernels/escape.py): the
    series ``particles_escaped`` (count) and ``escaped_mass`` (kg), both cumulative since the
    start. The first sample at which the escaped mass passes ``warn_fraction`` of the water's
    (the water present plus what escaped) warns, once, with the run's time."""

    def __init__(self, warn_fraction):
        self.warn_fraction = float(warn_fraction)
        self.warned = False

    def _check(self, sim, mass):
        if self.warned or mass <= 0.0:
            return
        n = sim.particle_count
        kind = sim.model.particle_kind.numpy()[:n]
        water = kind == KIND_NAMES["fluid"]
        present = float(np.sum(sim.model.particle_density.numpy()[:n][water].astype(np.float64) * sim.model.particle_volume.numpy()[:n][water]))
        if mass > self.warn_fraction * (present + mass):
            import warnings

            self.warned = True
            warnings.warn(f"t = {sim.time:.4g} s: {mass:.4g} kg of water ({100.0 * mass / (present + mass):.3g} % of it) has escaped the domain "
                          f"and was removed (on_escape = 'remove'; escape_warn_fraction = {self.warn_fraction:g}): look for a leaking wall "
                          f"or a too large time step", stacklevel=2)

    def state(self):
        return {"warned": np.array([int(self.warned)])}

    def load_state(self, st):
        if "warned" in st:
            self.warned = bool(int(st["warned"][0]))

    def diagnostics(self):
        from .state import COUNTERS

        parent = self

        class _Count(Diagnostic):
            name, units = "particles_escaped", "1"
            attrs = {"meaning": "water particles removed since the start because they left the domain or went non-finite (on_escape = 'remove')"}

            def sample(self, sim):
                return int(sim.state.counters.numpy()[COUNTERS["escaped"]])

        class _Mass(Diagnostic):
            name, units = "escaped_mass", "kg"
            attrs = {"meaning": "mass of those water particles (kg), cumulative"}

            def sample(self, sim):
                mass = float(sim.state.escaped_mass.numpy()[0])
                parent._check(sim, mass)
                return mass

            def state(self):
                return parent.state()

            def load_state(self, st):
                parent.load_state(st)

        return [_Count(), _Mass()]
