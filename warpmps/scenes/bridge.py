"""``bridge`` and ``bridge_small``: drift wood blocking a slab bridge (BRIEF sections 7-9).

Geometry (Fig. 1 of the paper; every length a parameter, at prototype scale, multiplied by
``scale`` when built). The model works in the channel frame: x downstream along the bed, y across
(the channel spans 0 <= y < width), z normal to the bed; the slope enters through gravity,
g = |g| (sin theta, 0, -cos theta), theta = atan(slope). "Horizontal" and "vertical" outputs are
rotated back to world axes.

- Channel: ``channel_length`` x ``width``, bed z = 0. Side walls ``upstream_wall_height`` high up to
  ``road_start``; from there to the end the side walls stop at ``bank_height`` and roads (fixed
  beds with the channel's slope, ``road_width`` wide, an outer parapet ``parapet_height`` high)
  join their tops. The paper gives neither side-wall height nor road width: the deck underside
  height (1.7 m) is taken for the bank, 1.0 m for the roads and parapets, 2.5 m for the upstream
  walls (taller, so that water backing up from the jam stays in the channel).
- Deck: a slab ``deck_thickness`` thick whose underside is ``deck_clearance`` above the bed, from
  ``deck_x`` to ``deck_x + deck_length`` (the paper does not give the deck's length along the
  stream: 1.0 m), across the channel and the roads. In the channel frame the deck is parallel to
  the bed; a horizontal deck would rise 0.02 m over its 1.0 m, a fifth of d0, below the lattice.
  Small wall particles (diameter ``small_ratio`` d0, contact only) sit at the centres of the
  lattice squares of its upstream face, so that the logs' small root particles cannot slip
  between the face's particles. ``piers`` > 0 adds that many piers (``pier_width`` wide) under the
  deck, spread evenly across the channel (the paper's outlook).
- Weir: ``weir_height`` high, ``weir_thickness`` long, at the downstream end. Past the end the
  water falls freely and is removed (the outflow) once below ``outflow_drop`` under the bed, or
  more than ``fall_length`` past the end. Water splashed out of the modelled region (over the
  parapets, or back past the inflow) is removed and counted the same way.
- Inflow: a soluble moving wall (kernels/inflow.py), ``buffer_layers`` lattice layers long,
  filling the depth upstream of x = 0, moving at U = Fr sqrt(g cos(theta) h) (Fr = ``froude``,
  h = ``depth``): q = U h per unit width (6.6 m^2/s at the defaults). The initial water fills the
  channel to the weir at depth h and moves at U.
- Logs (the paper's log, :class:`warpmps.bodies.LogParams`): released from x = ``feeder_x`` at
  ``feeder_rate`` per second from ``feeder_start``, ``log_count`` in all, roots downstream, their
  lowest particle ``feeder_gap`` above the still surface, the lateral position cycling through
  the 4 points (2k+1) width / 8 that split the width equally; ``jitter_position`` (m, uniform in
  x and y) and ``jitter_yaw`` (degrees, uniform) with ``seed`` perturb them. Release times and
  poses are drawn when the scene is built, so the seed fixes them and a restart repeats them.
  A log waits while another log is in its footprint (when the jam reaches back to the feeder),
  and starts above the local water where the water has risen (kernels/feeder.py), so that it is
  never released into another log or into the water.

Heights (depth, bank, deck, weir) are rounded to the particle lattice (multiples of d0).

``bridge_small`` is the same physics Froude-scaled by 0.4 (lengths x 0.4, velocities and times x
sqrt 0.4, discharge per width x 0.4^1.5, feed rate / sqrt 0.4) at the same d0 = 0.1 m (so
the flow is 6 particles deep instead of 15, the deck clearance one particle, and the log trunk
2 x 2 particles), with a shorter channel (9 m prototype instead of 30: deck at 6 m, roads from
3 m, feeder at 1 m, discharge measured at 0.5 m), 10 logs, and the feeder starting at 0.8 s (prototype; 0.51 s in the model) so that the
inflow is seen alone first: it keeps Fr = 1.15 and the ratios of log size, clearance and depth (to the
lattice's resolution). It is a CPU-sized check of the mechanism, not a prediction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..bodies import LogParams, log_shape, quat_from_axis_angle
from ..scene import Scene
from ..config import ConfigError, check_range
from ..diagnostics import ChannelLevel, DeckForce, Froude, LogsNearDeck, ParticleAccounting, SectionDischarge
from ..emitters import Inflow, LogFeeder, Outflow

DESCRIPTION = "the paper's scene: logs in a steep stream (Fr 1.15) jam under a slab bridge (~250k particles, GPU)"
DESCRIPTION_SMALL = "bridge scene Froude-scaled by 0.4, shortened, 10 logs (CPU-sized, a few minutes)"


@dataclass(frozen=True)
class Params(LogParams):
    """Bridge scene at prototype scale (m, s); ``scale`` multiplies every length except d0."""

    scale: float = 1.0
    channel_length: float = 30.0
    width: float = 3.0
    slope: float = 0.02
    depth: float = 1.5
    froude: float = 1.15
    buffer_layers: int = 4
    road_start: float = 10.0
    road_width: float = 1.0
    bank_height: float = 1.7
    parapet_height: float = 1.0
    upstream_wall_height: float = 2.5
    deck_x: float = 20.0
    deck_length: float = 1.0
    deck_thickness: float = 0.4
    deck_clearance: float = 1.7
    deck_small_particles: bool = True
    piers: int = 0
    pier_width: float = 0.3
    weir_height: float = 0.2
    weir_thickness: float = 0.3
    outflow_drop: float = 0.5
    fall_length: float = 1.5
    feeder_x: float = 2.0
    feeder_rate: float = 2.86
    feeder_start: float = 0.0
    log_count: int = 28
    feeder_gap: float = 0.05
    jitter_position: float = 0.0
    jitter_yaw: float = 0.0
    seed: int = 0
    level_offset: float = 1.0
    level_window: float = 0.4
    downstream_offset: float = 0.3
    discharge_x: float = 1.0
    range_length: float = 2.0
    capacity_factor: float = 1.5

    def __post_init__(self):
        super().__post_init__()
        check_range("scale", self.scale, 0.0, 10.0, lo_open=True)
        check_range("channel_length", self.channel_length, 0.0, None, lo_open=True)
        check_range("width", self.width, 0.0, None, lo_open=True)
        check_range("slope", self.slope, 0.0, 0.5)
        check_range("depth", self.depth, 0.0, None, lo_open=True)
        check_range("froude", self.froude, 0.0, 5.0, lo_open=True)
        check_range("buffer_layers", self.buffer_layers, 3, 20)
        check_range("road_start", self.road_start, 0.0, self.channel_length)
        check_range("road_width", self.road_width, 0.0, None)
        check_range("bank_height", self.bank_height, self.depth, None)
        check_range("parapet_height", self.parapet_height, 0.0, None)
        check_range("upstream_wall_height", self.upstream_wall_height, self.depth, None)
        check_range("deck_x", self.deck_x, self.feeder_x, self.channel_length - self.weir_thickness - self.deck_length)
        check_range("deck_length", self.deck_length, 0.0, None, lo_open=True)
        check_range("deck_thickness", self.deck_thickness, 0.0, None, lo_open=True)
        check_range("deck_clearance", self.deck_clearance, self.depth, None, lo_open=True)
        check_range("piers", self.piers, 0, 10)
        check_range("pier_width", self.pier_width, 0.0, self.width, lo_open=True)
        check_range("weir_height", self.weir_height, 0.0, self.depth)
        check_range("weir_thickness", self.weir_thickness, 0.0, None, lo_open=True)
        check_range("outflow_drop", self.outflow_drop, 0.0, None, lo_open=True)
        check_range("fall_length", self.fall_length, 0.0, None, lo_open=True)
        check_range("feeder_x", self.feeder_x, 0.0, self.channel_length)
        check_range("feeder_rate", self.feeder_rate, 0.0, None, lo_open=True)
        check_range("feeder_start", self.feeder_start, 0.0, None)
        check_range("log_count", self.log_count, 0, 10000)
        check_range("feeder_gap", self.feeder_gap, 0.0, None)
        check_range("jitter_position", self.jitter_position, 0.0, None)
        check_range("jitter_yaw", self.jitter_yaw, 0.0, 180.0)
        check_range("level_offset", self.level_offset, 0.0, self.deck_x)
        check_range("level_window", self.level_window, 0.0, None, lo_open=True)
        check_range("downstream_offset", self.downstream_offset, 0.0, None)
        check_range("discharge_x", self.discharge_x, 0.0, self.channel_length)
        check_range("range_length", self.range_length, 0.0, self.deck_x, lo_open=True)
        check_range("capacity_factor", self.capacity_factor, 1.0, 10.0)
        if self.d0 > self.depth * self.scale / 3.0:
            raise ConfigError(f"d0 = {self.d0!r} is too coarse for the scaled depth {self.depth * self.scale:g} m: allowed (0, depth * scale / 3]")


SMALL_DEFAULTS = {"scale": 0.4, "channel_length": 9.0, "road_start": 3.0, "deck_x": 6.0, "log_count": 10, "feeder_start": 0.8,
                  "feeder_x": 1.0, "discharge_x": 0.5}
"""bridge_small: Froude-scaled by 0.4 and shortened (see the module docstring)."""

SOLVER_DEFAULTS = {"gravity_ramp": 0.0}
RUN_DEFAULTS = {"duration": 10.0, "output_interval": 0.05}
RUN_DEFAULTS_SMALL = {"duration": 3.6, "output_interval": 0.05}


def slope_angle(p: Params) -> float:
    return math.atan(p.slope)


def solver_defaults_for(p: Params) -> dict:
    """Gravity tilted by the bed angle (the model is in the channel frame), unless the user sets it."""
    th = slope_angle(p)
    return {"gravity": (9.81 * math.sin(th), 0.0, -9.81 * math.cos(th))}


def _g_normal(solver):
    return -float(solver.gravity[2])


def _lattice_height(value, d):
    return max(1, int(round(value / d))) * d


def inflow_velocity(p: Params, solver) -> float:
    """U = Fr sqrt(g_n h) with the lattice depth h (m/s)."""
    h = _lattice_height(p.depth * p.scale, p.d0)
    return p.froude * math.sqrt(max(_g_normal(solver), 1e-9) * h)


def reference_speed(p: Params, solver) -> float:
    """The inflow velocity (c = 10 U: the water's Mach number stays near 0.1)."""
    return inflow_velocity(p, solver)


class Geometry:
    """The scene's lengths at model scale (m), on the lattice where needed."""

    def __init__(self, p: Params):
        s, d = p.scale, p.d0
        self.d = d
        self.L = round(p.channel_length * s / d) * d
        self.W = round(p.width * s / d) * d
        self.h = _lattice_height(p.depth * s, d)
        self.bank = _lattice_height(p.bank_height * s, d)
        self.up_wall = _lattice_height(p.upstream_wall_height * s, d)
        self.parapet = round(p.parapet_height * s / d) * d
        self.road_start = round(p.road_start * s / d) * d
        self.road_w = round(p.road_width * s / d) * d
        self.deck_x = round(p.deck_x * s / d) * d
        self.deck_len = max(2, round(p.deck_length * s / d)) * d
        self.deck_z0 = _lattice_height(p.deck_clearance * s, d)
        self.deck_t = max(2, round(p.deck_thickness * s / d)) * d
        self.weir_h = round(p.weir_height * s / d) * d
        self.weir_t = max(1, round(p.weir_thickness * s / d)) * d
        self.buffer = p.buffer_layers * d
        self.pier_w = max(1, round(p.pier_width * s / d)) * d
        self.drop = p.outflow_drop * s
        self.fall = max(p.fall_length * s, 3 * d)
        self.feeder_x = p.feeder_x * s
        if self.deck_z0 <= self.h:
            raise ConfigError(f"deck_clearance = {p.deck_clearance!r} m rounds to {self.deck_z0:g} m at d0 = {d:g}, not above the depth "
                              f"{self.h:g} m: allowed (depth + d0 / scale, inf)")
        if self.deck_x + self.deck_len > self.L - self.weir_t:
            raise ConfigError(f"deck_x = {p.deck_x!r} m puts the deck past the weir: allowed up to "
                              f"{(self.L - self.weir_t - self.deck_len) / s:g} m")


def _dilate(mask, times):
    """Chebyshev dilation of a boolean 3D array by `times` cells."""
    out = mask.copy()
    for _ in range(times):
        m = out.copy()
        for axis in range(3):
            a = m.copy()
            sl_lo = [slice(None)] * 3
            sl_hi = [slice(None)] * 3
            sl_lo[axis], sl_hi[axis] = slice(1, None), slice(None, -1)
            a[tuple(sl_lo)] |= m[tuple(sl_hi)]
            a[tuple(sl_hi)] |= m[tuple(sl_lo)]
            m = a
        out = m
    return out


def classify(g: Geometry, p: Params):
    """Cell centres of the lattice and their class: 0 void, 1 open (water may go), 2 solid, 3 deck
    (solid); plus the channel mask. Returns (centres per axis, klass)."""
    d = g.d
    layers = 3
    y_lo = -(g.road_w if g.road_w > 0 else 0.0) - layers * d
    y_hi = g.W + (g.road_w if g.road_w > 0 else 0.0) + layers * d
    z_top = max(g.up_wall, g.bank + g.parapet, g.deck_z0 + g.deck_t) + layers * d
    xs = -g.buffer - layers * d + (np.arange(int(round((g.L + g.fall + g.buffer + layers * d) / d))) + 0.5) * d
    ys = y_lo + (np.arange(int(round((y_hi - y_lo) / d))) + 0.5) * d
    zs = -layers * d + (np.arange(int(round((z_top + layers * d) / d))) + 0.5) * d
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    klass = np.zeros(X.shape, np.int8)
    in_channel = (Y >= 0) & (Y < g.W)
    roads = (X >= g.road_start) & (X < g.L) & (((Y >= -g.road_w) & (Y < 0)) | ((Y >= g.W) & (Y < g.W + g.road_w))) if g.road_w > 0 else np.zeros_like(in_channel)
    open_ = (in_channel & (X >= -g.buffer) & (X < g.L) & (Z >= 0)) | (roads & (Z >= g.bank)) | (X >= g.L)
    footprint = (X < g.L) & (X >= -g.buffer - layers * d)
    # walls: everything of the footprint that is not open, below the wall tops
    wall_top = np.where(X < g.road_start, g.up_wall, g.bank + g.parapet)
    outer = (Y < 0) | (Y >= g.W)
    solid = footprint & ~open_ & ((Z < 0) | (outer & (Z < wall_top)))
    solid &= ~((X < -g.buffer) & (Z >= 0) & ~outer)  # behind the inflow: the bed only
    weir = in_channel & (X >= g.L - g.weir_t) & (X < g.L) & (Z >= 0) & (Z < g.weir_h)
    deck = (X >= g.deck_x) & (X < g.deck_x + g.deck_len) & (Z >= g.deck_z0) & (Z < g.deck_z0 + g.deck_t) & (Y >= y_lo + layers * d) & (Y < y_hi - layers * d)
    piers = np.zeros_like(deck)
    n_w = int(round(g.pier_w / d))
    iy = np.floor(Y / d + 1e-6).astype(int)  # lattice column of each cell centre
    for k in range(p.piers):
        yc = g.W * (k + 1) / (p.piers + 1)
        i0 = int(round(yc / d - 0.5 * n_w))  # the n_w lattice columns centred nearest yc
        piers |= in_channel & (X >= g.deck_x) & (X < g.deck_x + g.deck_len) & (Z >= 0) & (Z < g.deck_z0) & (iy >= i0) & (iy < i0 + n_w)
    klass[open_] = 1
    klass[solid] = 2
    klass[weir | piers] = 2
    klass[deck] = 3
    return (xs, ys, zs), klass


def build(b, p: Params, solver):
    g = Geometry(p)
    d = g.d
    (xs, ys, zs), klass = classify(g, p)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    open_ = klass == 1
    near = [None] + [_dilate(open_, k) for k in (1, 2, 3)]
    solid = klass >= 2
    U = inflow_velocity(p, solver)

    in_channel = (Y >= 0) & (Y < g.W)
    water = open_ & in_channel & (X >= 0) & (X < g.L - g.weir_t) & (Z < g.h)
    buffer = open_ & in_channel & (X >= -g.buffer) & (X < 0) & (Z < g.h)
    pos = np.stack([X, Y, Z], axis=-1)
    b.add_particles(pos[water], "fluid", velocity=(U, 0.0, 0.0))
    b.add_particles(pos[buffer], "inflow", velocity=(U, 0.0, 0.0))
    for deck_part in (False, True):
        sel = solid & ((klass == 3) == deck_part)
        if deck_part:
            deck_lo = b.count
        b.add_particles(pos[sel & near[1]], "wall")
        b.add_particles(pos[sel & near[3] & ~near[1]], "dummy")
    if p.deck_small_particles:
        face_y = ys[(ys >= -g.road_w) & (ys < g.W + g.road_w)]
        face_z = zs[(zs >= g.deck_z0) & (zs < g.deck_z0 + g.deck_t)]
        yy, zz = np.meshgrid(0.5 * (face_y[1:] + face_y[:-1]), 0.5 * (face_z[1:] + face_z[:-1]), indexing="ij")
        small = np.column_stack([np.full(yy.size, g.deck_x + 0.5 * d), yy.ravel(), zz.ravel()])
        b.add_particles(small, "small_wall", diameter=p.small_ratio * d)
    deck_hi = b.count

    # logs: released by the feeder, no particle until then
    lp = LogParams(d0=d, trunk_length=p.trunk_length * p.scale, trunk_diameter=p.trunk_diameter * p.scale, root_length=p.root_length * p.scale,
                   roots=p.roots, root_spread=p.root_spread, small_ratio=p.small_ratio, specific_gravity=p.specific_gravity)
    shape = log_shape(lp, solver.rho0)
    rng = np.random.default_rng(p.seed)
    times, poses, vels = [], [], []
    from ..bodies import body_mass_properties, quat_to_matrix

    mass, com, inv_inertia, inertia = body_mass_properties(shape)
    rest = shape.points - com
    for k in range(p.log_count):
        t = p.feeder_start * math.sqrt(p.scale) + k / (p.feeder_rate / math.sqrt(p.scale))
        yaw = math.radians(rng.uniform(-p.jitter_yaw, p.jitter_yaw)) if p.jitter_yaw > 0 else 0.0
        jx, jy = (rng.uniform(-p.jitter_position, p.jitter_position, 2) * p.scale) if p.jitter_position > 0 else (0.0, 0.0)
        q = np.asarray(quat_from_axis_angle((0.0, 0.0, 1.0), yaw), np.float64)
        r = rest @ quat_to_matrix(q).T
        z = g.h + p.feeder_gap * p.scale - float(np.min(r[:, 2] - 0.5 * shape.diameters))
        y = g.W * (2 * (k % 4) + 1) / 8.0 + jy
        c = np.array([g.feeder_x + jx, y, z])
        times.append(t)
        poses.append(np.concatenate([c, q]))
        vels.append((U, 0.0, 0.0))
        b.bodies.append({"mass": mass, "inv_inertia": inv_inertia, "q": np.concatenate([c, q]), "v": np.array([U, 0.0, 0.0]),
                         "w": np.zeros(3), "L": np.zeros(3), "name": f"log_{k:03d}", "volume": float(np.sum(shape.diameters**3))})
    feeder = LogFeeder(shape, times, poses, vels, surface_ref=g.h) if p.log_count else None

    n_initial = b.count
    inflow_per_s = g.W * g.h * U / d**3
    capacity = int(p.capacity_factor * n_initial) + p.log_count * len(shape.kinds) + int(0.5 * inflow_per_s) + 1024
    b.capacity = capacity
    b.domain_margin = 2.0 * g.fall

    # diagnostics
    th = slope_angle(p)
    x_face = g.deck_x
    up = ChannelLevel("level_upstream", x_face - p.level_offset * p.scale, p.level_window * p.scale, 0.0, g.W, d)
    down = ChannelLevel("level_downstream", x_face + g.deck_len + p.downstream_offset * p.scale, p.level_window * p.scale, 0.0, g.W, d)
    inflow_level = ChannelLevel("level_inflow", p.discharge_x * p.scale, p.level_window * p.scale, 0.0, g.W, d)
    q = SectionDischarge(p.discharge_x * p.scale, max(p.level_window * p.scale, 2 * d), 0.0, g.W)
    fr = Froude(q, inflow_level, g.W, _g_normal(solver))
    b.add_diagnostic(up, down, inflow_level, q, fr)
    b.add_diagnostic(LogsNearDeck(x_face, p.range_length * p.scale, -g.road_w, g.W + g.road_w, g.deck_z0 + g.deck_t + g.up_wall, d, g.W * g.h))
    force = DeckForce(deck_lo, deck_hi, th)
    b.add_diagnostic(force, *force.parts())
    b.add_diagnostic(ParticleAccounting(solver.rho0 * d**3))

    b.add_emitter(Inflow(0.0, g.buffer, (U, 0.0, 0.0)))
    b.add_emitter(Outflow(g.L, -g.drop, x_far=g.L + g.fall, x_back=-g.buffer - 3 * d, y_lo=-g.road_w - 3 * d, y_hi=g.W + g.road_w + 3 * d,
                          z_floor=-g.drop - 4 * d))
    if feeder is not None:
        b.add_emitter(feeder)
    attrs = {"channel_length": g.L, "width": g.W, "depth": g.h, "inflow_velocity": U, "unit_discharge": U * g.h, "discharge": U * g.h * g.W,
             "froude": p.froude, "slope": p.slope, "slope_angle": th, "deck_x": g.deck_x, "deck_length": g.deck_len,
             "deck_underside": g.deck_z0, "deck_thickness": g.deck_t, "bank_height": g.bank, "road_start": g.road_start, "road_width": g.road_w,
             "weir_height": g.weir_h, "feeder_x": g.feeder_x, "log_particles": len(shape.kinds), "log_length": float(np.ptp(shape.points[:, 0]) + d),
             "scale": p.scale, "release_time": np.asarray(times, np.float64), "frame": "channel: x downstream along the bed, y across, z normal to the bed"}
    b.attrs.update(attrs)
    b.body_shapes = [(rest, shape.diameters)] * p.log_count
    b.set_fates(lambda sim: log_fates(sim, g, U, attrs["log_length"], p.scale))


FATES = ("not released", "passed under the bridge", "held at the bridge", "on a road", "in the channel upstream")


def log_fates(sim, g: Geometry, U, log_length, scale=1.0, window=0.5):
    """Each log's fate at the current time (strings of FATES):
    not released; passed under the bridge (centre of mass downstream of the deck, or removed at
    the outflow); on a road (centre of mass outside the channel's width, above the bank top minus
    half a d0); held at the bridge (centre of mass within a log length plus 1 m (x scale) of the
    deck face, and its mean speed over the last ``window`` seconds (x sqrt scale) of samples below
    0.3 U); in the channel upstream (the rest)."""
    from ..state import COUNTERS

    released = int(sim.state.counters.numpy()[COUNTERS["logs_released"]])
    st = sim.body_state()
    n = sim.particle_count
    body = sim.model.particle_body.numpy()[:n]
    has = np.bincount(body[body >= 0], minlength=sim.model.body_count) > 0
    t = np.asarray(sim.series["time"])
    pos = sim.bodies_array("position") if len(sim.bodies["position"]) else st["position"][None]
    w = window * math.sqrt(scale)
    j0 = int(np.searchsorted(t, t[-1] - w)) if len(t) > 1 else 0
    span = max(t[-1] - t[j0], 1e-9) if len(t) > 1 else 1e-9
    out = []
    for k in range(sim.model.body_count):
        c = st["position"][k]
        mean_speed = np.linalg.norm(pos[-1, k] - pos[j0, k]) / span if len(t) > 1 and t[-1] - t[j0] > 0 else np.linalg.norm(st["velocity"][k])
        if k >= released:
            out.append(FATES[0])
        elif not has[k] or c[0] >= g.deck_x + g.deck_len:
            out.append(FATES[1])
        elif (c[1] < 0 or c[1] >= g.W) and c[2] > g.bank - 0.5 * g.d:
            out.append(FATES[3])
        elif c[0] >= g.deck_x - (log_length + 1.0 * scale) and mean_speed < 0.3 * U:
            out.append(FATES[2])
        else:
            out.append(FATES[4])
    return out


class Bridge(Scene):
    name = "bridge"
    description = DESCRIPTION
    Params = Params
    solver_defaults = SOLVER_DEFAULTS
    run_defaults = RUN_DEFAULTS

    def solver_defaults_for(self, p):
        return solver_defaults_for(p)

    def reference_speed(self, p, solver):
        return reference_speed(p, solver)

    def build(self, b, p, solver):
        build(b, p, solver)


class BridgeSmall(Bridge):
    name = "bridge_small"
    description = DESCRIPTION_SMALL
    param_defaults = SMALL_DEFAULTS
    run_defaults = RUN_DEFAULTS_SMALL


BRIDGE = Bridge()
BRIDGE_SMALL = BridgeSmall()
