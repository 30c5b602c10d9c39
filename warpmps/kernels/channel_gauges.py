"""Channel gauges of the bridge scene (BRIEF section 9), in the channel frame: x downstream along
the bed, y across, z normal to the bed (m).

Level (column method): the gauge window [x0, x0 + nx d) x [y0, y0 + ny d) is cut into d x d
columns. In each column, z_top is the highest water-particle top (z + d/2); the column's level is
the volume of water and log particles below z_top divided by the column area, so a floating log
in the window counts with its submerged part (as the water surface it lifts) and a log in air
does not. The gauge level is the mean over the window's columns (``column_top`` then
``column_fill``).

Discharge through x = x_s:  Q = sum_{water j, |x_j - x_s| < l/2} V_j u_j,x / l.

Projected area: log particles (``rigid``) with x0 <= x < x1 mark the d x d cell of the
cross-section (y, z) they fall in; the marked cells' area is the logs' projected area. A body
with a marked particle is "in range".
"""

import warp as wp

from .common import FLUID, RIGID, is_moving
from .gauges import is_live
from .particles import Particles

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.struct
class Columns:
    """A gauge window of nx x ny columns of side d (m), from (x0, y0) (m), channel frame."""

    x0: float
    y0: float
    d: float
    nx: int
    ny: int


@wp.func
def column_of(x: wp.vec3, w: Columns):
    ix = int(wp.floor((x[0] - w.x0) / w.d))
    iy = int(wp.floor((x[1] - w.y0) / w.d))
    if ix < 0 or iy < 0 or ix >= w.nx or iy >= w.ny:
        return -1
    return ix * w.ny + iy


@wp.kernel
def column_top(
    count: wp.array(dtype=wp.int32),
    window: Columns,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    col_top: wp.array(dtype=float),
):
    i = wp.tid()
    if not is_live(i, count, props, FLUID):
        return
    x = particle_x[i]
    c = column_of(x, window)
    if c >= 0:
        wp.atomic_max(col_top, c, x[2] + 0.5 * props.diameter[i])


@wp.kernel
def column_fill(
    count: wp.array(dtype=wp.int32),
    window: Columns,
    z_bed: float,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    col_top: wp.array(dtype=float),
    col_sum: wp.array(dtype=float),
):
    i = wp.tid()
    if i >= count[0] or not is_moving(props.kind[i]):  # water and log particles
        return
    x = particle_x[i]
    c = column_of(x, window)
    if c >= 0 and x[2] < col_top[c] and x[2] >= z_bed:
        wp.atomic_add(col_sum, c, props.volume[i])


@wp.kernel
def section_flux(
    count: wp.array(dtype=wp.int32),
    x_s: float,
    length: float,
    y0: float,
    y1: float,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    particle_v: wp.array(dtype=wp.vec3),
    flux: wp.array(dtype=float),
):
    i = wp.tid()
    if not is_live(i, count, props, FLUID):
        return
    x = particle_x[i]
    if wp.abs(x[0] - x_s) < 0.5 * length and x[1] >= y0 and x[1] < y1:
        wp.atomic_add(flux, 0, props.volume[i] * particle_v[i][0] / length)


@wp.kernel
def projected_area(
    count: wp.array(dtype=wp.int32),
    x0: float,
    x1: float,
    y0: float,
    z0: float,
    d: float,
    ny: int,
    nz: int,
    props: Particles,
    particle_x: wp.array(dtype=wp.vec3),
    cell_mark: wp.array(dtype=wp.int32),
    body_in_range: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if not is_live(i, count, props, RIGID):
        return
    x = particle_x[i]
    if x[0] < x0 or x[0] >= x1:
        return
    iy = int(wp.floor((x[1] - y0) / d))
    iz = int(wp.floor((x[2] - z0) / d))
    if iy >= 0 and iy < ny and iz >= 0 and iz < nz:
        cell_mark[iz * ny + iy] = 1
    b = props.body[i]
    if b >= 0:
        body_in_range[b] = 1
