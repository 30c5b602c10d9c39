"""The bridge scene's geometry: its lengths on the lattice, and the classification of every lattice
cell as open (water may go), solid or deck, built from :class:`warpmps.geometry.Box` primitives."""

from __future__ import annotations

import numpy as np

from ...config import ConfigError
from ...geometry import Box
from ...memory import check_lattice

def _lattice_height(value, d):
    return max(1, int(round(value / d))) * d


class Geometry:
    """The scene's lengths at model scale (m), on the lattice where needed."""

    def __init__(self, p):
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


def classify(g: Geometry, p):
    """Cell centres of the lattice and their class: 0 void, 1 open (water may go), 2 solid, 3 deck
    (solid); plus the channel mask. Returns (centres per axis, klass)."""
    d = g.d
    layers = 3
    y_lo = -(g.road_w if g.road_w > 0 else 0.0) - layers * d
    y_hi = g.W + (g.road_w if g.road_w > 0 else 0.0) + layers * d
    z_top = max(g.up_wall, g.bank + g.parapet, g.deck_z0 + g.deck_t) + layers * d
    check_lattice([(g.L + g.fall + g.buffer + layers * d) / d, (y_hi - y_lo) / d, (z_top + layers * d) / d], d, "the bridge scene")
    xs = -g.buffer - layers * d + (np.arange(int(round((g.L + g.fall + g.buffer + layers * d) / d))) + 0.5) * d
    ys = y_lo + (np.arange(int(round((y_hi - y_lo) / d))) + 0.5) * d
    zs = -layers * d + (np.arange(int(round((z_top + layers * d) / d))) + 0.5) * d
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    klass = np.zeros(X.shape, np.int8)
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    big = 1.0e30  # "unbounded" along an axis

    def box(lo, hi):
        if any(h <= lo_ for lo_, h in zip(lo, hi)):  # an empty box (a zero width, height or length)
            return np.zeros(X.shape, bool)
        return Box(lo, hi).inside(pts).reshape(X.shape)

    x_back = -g.buffer - layers * d
    # open: the channel above the bed (with the inflow buffer), the roads above the banks, past the end
    open_ = box((-g.buffer, 0.0, 0.0), (g.L, g.W, big)) | box((g.L, -big, -big), (big, big, big))
    if g.road_w > 0:
        open_ |= box((g.road_start, -g.road_w, g.bank), (g.L, 0.0, big)) | box((g.road_start, g.W, g.bank), (g.L, g.W + g.road_w, big))
    # solid: the ground below the bed, the side walls up to their tops (taller upstream of the roads)
    top_down = g.bank + g.parapet
    solid = (box((x_back, -big, -big), (g.L, big, 0.0))
             | box((x_back, -big, -big), (g.road_start, 0.0, g.up_wall)) | box((x_back, g.W, -big), (g.road_start, big, g.up_wall))
             | box((g.road_start, -big, -big), (g.L, 0.0, top_down)) | box((g.road_start, g.W, -big), (g.L, big, top_down)))
    solid &= ~open_
    solid &= ~box((-big, 0.0, 0.0), (-g.buffer, g.W, big))  # behind the inflow: the bed only
    weir = box((g.L - g.weir_t, 0.0, 0.0), (g.L, g.W, g.weir_h))
    deck = box((g.deck_x, y_lo + layers * d, g.deck_z0), (g.deck_x + g.deck_len, y_hi - layers * d, g.deck_z0 + g.deck_t))
    piers = np.zeros_like(deck)
    n_w = int(round(g.pier_w / d))
    for k in range(p.piers):
        yc = g.W * (k + 1) / (p.piers + 1)
        i0 = int(round(yc / d - 0.5 * n_w))  # the n_w lattice columns centred nearest yc
        piers |= box((g.deck_x, max(i0 * d, 0.0), 0.0), (g.deck_x + g.deck_len, min((i0 + n_w) * d, g.W), g.deck_z0))
    klass[open_] = 1
    klass[solid] = 2
    klass[weir | piers] = 2
    klass[deck] = 3
    return (xs, ys, zs), klass


