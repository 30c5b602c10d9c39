"""Building the bridge scene on a SceneBuilder: channel, deck, inflow buffer, logs for the feeder,
gauges, emitters and fates."""

from __future__ import annotations

import math

import numpy as np

from ...config import ConfigError
from ...bodies import LogParams, body_mass_properties, log_shape, quat_from_axis_angle, quat_to_matrix
from .fates import log_fates
from ...geometry import dilate
from .geometry import Geometry, classify
from .physics import _g_normal, inflow_velocity, slope_angle

def _parts(pts, g):
    """The named part of the channel each boundary particle at ``pts`` [N, 3] (m) belongs to: the
    side walls and roads by side (``wall_y_min`` is the one nearest a viewer at y < 0), the weir,
    the piers under the deck, and the bed."""
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    part = np.full(len(pts), "bed", dtype=object)
    inside = (y >= 0.0) & (y < g.W) & (z >= 0.0)
    part[inside & (x >= g.L - g.weir_t)] = "weir"
    part[inside & (x >= g.deck_x) & (x < g.deck_x + g.deck_len)] = "piers"
    part[y < 0.0] = "wall_y_min"
    part[y >= g.W] = "wall_y_max"
    return part


def _log(p, rho0=1000.0):
    """The scene's log (bodies.LogShape) at the scene's scale and d0."""
    # Params checked trunk sizes >= d0 / scale; max() takes back the round-off of the product (0.01 x 0.7 < 0.007)
    lp = LogParams(d0=p.d0, trunk_length=max(p.d0, p.trunk_length * p.scale), trunk_diameter=max(p.d0, p.trunk_diameter * p.scale),
                   root_length=p.root_length * p.scale,
                   roots=p.roots, root_spread=p.root_spread, small_ratio=p.small_ratio, specific_gravity=p.specific_gravity)
    return log_shape(lp, rho0)


def release_width(shape, yaw_deg):
    """Widths across the channel (m, along y) of the log turned by yaw_deg (degrees, an array)
    about z, particle diameters included: the span the release must fit in."""
    pts = shape.points - shape.points.mean(axis=0)
    a = np.radians(np.asarray(yaw_deg, np.float64))[:, None]
    y = np.sin(a) * pts[None, :, 0] + np.cos(a) * pts[None, :, 1]
    r = 0.5 * shape.diameters[None, :]
    return np.max(y + r, axis=1) - np.min(y - r, axis=1)


def check_release_yaw(p, g):
    """Refuse a jitter_yaw at which some seed would draw a log wider than the channel (the draw is
    uniform in [-jitter_yaw, jitter_yaw]): checked on a 0.25 deg grid of that range, before any
    seed is drawn. The build still checks each drawn yaw."""
    shape = _log(p)
    yaws = np.linspace(-p.jitter_yaw, p.jitter_yaw, 2 * int(math.ceil(4 * p.jitter_yaw)) + 1)
    w = release_width(shape, yaws)
    bad = w > g.W
    if bad.any():
        worst = int(np.argmax(w))
        first_bad = np.abs(yaws[bad]).min()  # every yaw of smaller magnitude fits (on the grid)
        fits = np.abs(yaws)[np.abs(yaws) < first_bad]
        allowed = float(fits.max()) if fits.size else 0.0
        raise ConfigError(f"jitter_yaw = {p.jitter_yaw!r} deg: a log released at yaw {yaws[worst]:.3g} deg is {w[worst]:.4g} m across, "
                          f"wider than the channel ({g.W:.4g} m), so some seeds could not be built; allowed: jitter_yaw <= {allowed:.3g} deg")


def build(b, p, solver):
    from ...diagnostics import ChannelLevel, DeckForce, Froude, LogsNearDeck, ParticleAccounting, SectionDischarge  # Warp: imported when built
    from ...emitters import Inflow, LogFeeder, Outflow
    g = Geometry(p)
    d = g.d
    (xs, ys, zs), klass = classify(g, p)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    open_ = klass == 1
    near = [None] + [dilate(open_, k) for k in (1, 2, 3)]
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
        wall, dummy = sel & near[1], sel & near[3] & ~near[1]
        b.add_particles(pos[wall], "wall", part="deck" if deck_part else _parts(pos[wall], g))
        b.add_particles(pos[dummy], "dummy", part="deck" if deck_part else _parts(pos[dummy], g))
    if p.deck_small_particles:
        face_y = ys[(ys >= -g.road_w) & (ys < g.W + g.road_w)]
        face_z = zs[(zs >= g.deck_z0) & (zs < g.deck_z0 + g.deck_t)]
        yy, zz = np.meshgrid(0.5 * (face_y[1:] + face_y[:-1]), 0.5 * (face_z[1:] + face_z[:-1]), indexing="ij")
        small = np.column_stack([np.full(yy.size, g.deck_x + 0.5 * d), yy.ravel(), zz.ravel()])
        b.add_particles(small, "small_wall", diameter=p.small_ratio * d, part="deck")
    deck_hi = b.count

    # logs: released by the feeder, no particle until then
    shape = _log(p, solver.rho0)
    rng = np.random.default_rng(p.seed)
    times, poses, vels = [], [], []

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
        # kept clear of the side walls: a log released into a wall is thrown out and blocks the feeder
        y_lo = -float(np.min(r[:, 1] - 0.5 * shape.diameters))
        y_hi = g.W - float(np.max(r[:, 1] + 0.5 * shape.diameters))
        if y_lo > y_hi:
            raise ConfigError(f"jitter_yaw = {p.jitter_yaw!r} deg: log {k} at yaw {math.degrees(yaw):.3g} deg is wider than the channel "
                              f"({y_lo + (g.W - y_hi):.4g} m across, width {g.W:.4g} m); allowed: a smaller jitter_yaw")
        y = min(max(y, y_lo), y_hi)
        c = np.array([g.feeder_x + jx, y, z])
        times.append(t)
        poses.append(np.concatenate([c, q]))
        vels.append((U, 0.0, 0.0))
    feeder = LogFeeder(shape, times, poses, vels, surface_ref=g.h, names=[f"log_{k:03d}" for k in range(p.log_count)]) if p.log_count else None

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
    force = DeckForce(deck_lo, deck_hi, th, average=p.deck_force_average)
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
    first = min(times) if times else None
    b.set_fates(lambda sim: log_fates(sim, g, U, attrs["log_length"], p.scale, first_release=first))


