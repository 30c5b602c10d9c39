"""No wall penetration: a water particle whose new position lies inside a wall or dummy cell is put
back on the solid's surface.

Walls and dummies sit on lattice cells of side d_j centred on them, and the union of the cells is
the solid. A water particle i is behind the wall when its position x_i (at t + dt) lies in a cell,
|x_i - x_j|_inf < d_j / 2. Its outward direction is the gradient of the boundary particles around it,

    n_i = sum_{j boundary, r_ij < r_w} w(r_ij, r_w) (x_i - x_j) / r_ij,   normalised,  r_w = 1.5 d_max,

(all the solid lies on one side of a particle near or in its first layers); the particle moves
along n_i out of the cell that holds it (to where the ray x_i + t n_i leaves the cell, plus 10^-3 d_j / 2), and
loses the part of its velocity into the solid, u_i <- u_i - min(u_i . n_i, 0) n_i (the wall is
inelastic, as the collision model's wall contact with restitution 0). Each correction is counted
into the step's tally of its member, which ``commit_corrections`` adds to the counters after the
step's commit unless the guard tripped (a tripped step commits nothing and so counts nothing).
The candidates are read from x* (walls and dummies do not move: x* is their position). They come
from the step's neighbour list where it holds every wall and dummy within r_w of x_i
(:func:`.neighbors.listed_static`: |x_i - x_ref_i| + r_w at most the list radius, which the list's
radius, 2.1 d_max plus the skin, leaves 0.6 d_max for), else from the hash grid.
"""

import warp as wp

from .common import DUMMY, FLUID, N_COUNTERS, NO_TRIP, WALL, MPSParams, weight
from .inflow import C_WALL_CORRECTIONS
from .neighbors import listed_static
from .pair_loop import pair_inputs, pair_kernel, pair_sum

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@pair_inputs(slack=False)  # count, props, x: x* (m): where the walls and dummies are
class Inputs:
    params: MPSParams
    x_new: wp.array(dtype=wp.vec3)  # positions at t + dt (m), checked


@wp.struct
class Outputs:
    x_new: wp.array(dtype=wp.vec3)  # positions at t + dt (m), corrected in place
    v_new: wp.array(dtype=wp.vec3)  # velocities at t + dt (m/s), corrected in place
    corrections: wp.array(dtype=wp.int32)  # this step's corrections of member m (0 alone) at [m]


@pair_sum(filtered=False)  # x, radius: r_w (m); skip
class Sum:
    n: wp.vec3  # the gradient sum
    cell: int  # the boundary particle whose cell holds x_i, or -1


@wp.func
def begin(inp: Inputs, out: Outputs, i: int):
    s = Sum()
    s.skip = 0
    s.x = inp.x_new[i]
    s.radius = 1.5 * inp.params.query_radius / inp.params.re_ratio
    s.n = wp.vec3(0.0)
    s.cell = -1
    return s


@wp.func
def pair(inp: Inputs, s: Sum, i: int, j: int, rij: wp.vec3, r2: float):
    """Adds w(r, r_w) (x_i - x_j) / r for a wall or dummy j; notes j if its cell holds x_i."""
    kj = inp.props.kind[j]
    if kj != WALL and kj != DUMMY:
        return s
    r = wp.sqrt(r2)
    t = s
    t.n = s.n - (weight(r, s.radius) / r) * rij
    h = 0.5 * inp.props.diameter[j]
    if wp.abs(rij[0]) < h and wp.abs(rij[1]) < h and wp.abs(rij[2]) < h:
        t.cell = j
    return t


@wp.func
def finish(inp: Inputs, out: Outputs, s: Sum, i: int):
    if s.cell < 0:
        return
    length = wp.length(s.n)
    if length <= 0.0:
        return
    n = s.n / length
    j = s.cell
    # leave the cell along n: the smallest t with x_i + t n on the cell's boundary (the ray's exit),
    # plus 1e-3 h so that the particle is clearly outside
    h = 0.5 * inp.props.diameter[j]
    rel = s.x - inp.x[j]
    t = float(1.0e30)
    for a in range(3):
        if n[a] > 1.0e-6:
            t = wp.min(t, (h - rel[a]) / n[a])
        elif n[a] < -1.0e-6:
            t = wp.min(t, (-h - rel[a]) / n[a])
    out.x_new[i] = s.x + (t + 1.0e-3 * h) * n
    v = out.v_new[i]
    vn = wp.dot(v, n)
    if vn < 0.0:
        out.v_new[i] = v - vn * n
    wp.atomic_add(out.corrections, inp.props.member[i], 1)


wall_penetration = pair_kernel("wall_penetration", Inputs, Outputs, Sum, begin, pair, finish, only=FLUID, covered=listed_static)


@wp.kernel
def commit_corrections(
    guard_key: wp.array(dtype=wp.int32),
    counters: wp.array(dtype=wp.int32),
    step_corrections: wp.array(dtype=wp.int32),
):
    """counters[m N_COUNTERS + C_WALL_CORRECTIONS] += step_corrections[m] unless the step's guard
    tripped; the step's tally is zeroed either way (one thread per member)."""
    m = wp.tid()
    if guard_key[0] == NO_TRIP:
        counters[m * N_COUNTERS + C_WALL_CORRECTIONS] = counters[m * N_COUNTERS + C_WALL_CORRECTIONS] + step_corrections[m]
    step_corrections[m] = 0
