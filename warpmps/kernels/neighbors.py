"""Neighbour lists from the hash grid.

``collect_neighbors`` writes, for every active particle, the indices of all other active particles
with |x_j - x_i| < radius into a padded list, so that a test can compare the grid's answer with
brute force. :class:`NeighborList` is the list the solver's passes share within a step.
"""

import warp as wp

from .common import DUMMY, REMOVED, sees

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.struct
class Members:
    """The members of a batch (warpmps.batch): several simulations side by side in one particle
    array, each in its own coordinates. The hash grid holds member m's particle at

        x_i + o_m,    o_m = (a p_x, b p_y, c p_z),  m = a + n_x (b + n_y c),

    (the member lattice of pitch p, larger than one member's domain), so that the members fall in
    different cells; a query of particle i at x_i + o_(m_i), widened by ``eps`` (the float32
    rounding of x + o, m), keeps only candidates of i's member. Positions themselves are never
    offset. ``count`` = 1 (a single simulation): no offset, no filter."""

    count: int  # members in the array (1: not a batch)
    member: wp.array(dtype=wp.int32)  # each slot's member (the particle record's field)
    pitch: wp.vec3  # spacing of the member lattice (m)
    nx: int
    ny: int
    eps: float  # widening of a query for the rounding of x + o (m)


@wp.func
def member_offset(mem: Members, m: int):
    """o_m: where member m's particles sit in the hash grid, relative to their coordinates (m)."""
    a = m % mem.nx
    b = (m / mem.nx) % mem.ny
    c = m / (mem.nx * mem.ny)
    return wp.vec3(float(a) * mem.pitch[0], float(b) * mem.pitch[1], float(c) * mem.pitch[2])


@wp.func
def grid_point(mem: Members, i: int, x: wp.vec3):
    """Where slot i at x is (or is queried) in the hash grid (m)."""
    if mem.count > 1:
        return x + member_offset(mem, mem.member[i])
    return x


@wp.func
def grid_reach(mem: Members, radius: float):
    """A query radius widened for the rounding of grid_point (m)."""
    if mem.count > 1:
        return radius + mem.eps
    return radius


@wp.func
def same_member(mem: Members, i: int, j: int):
    """Whether slots i and j belong to the same simulation."""
    if mem.count > 1:
        return mem.member[i] == mem.member[j]
    return True


@wp.kernel
def grid_points(count: wp.array(dtype=wp.int32), mem: Members, particle_x: wp.array(dtype=wp.vec3),
                points: wp.array(dtype=wp.vec3)):
    """points_i = x_i + o_(m_i) (m): the positions a batch's hash grid is built on; the slots past
    the active ones keep their own positions (parked far below the domain, spread out)."""
    i = wp.tid()
    if i >= count[0]:
        points[i] = particle_x[i]
        return
    points[i] = grid_point(mem, i, particle_x[i])


@wp.kernel
def collect_neighbors(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    radius: float,
    max_neighbors: int,
    neighbor_count: wp.array(dtype=wp.int32),
    neighbor_index: wp.array2d(dtype=wp.int32),
):
    """neighbor_index[i, :neighbor_count[i]] = { j != i : |x_j - x_i| < radius }."""
    i = wp.tid()
    if i >= count[0]:
        return
    xi = x[i]
    k = int(0)
    for j in wp.hash_grid_query(grid, xi, radius):
        if j != i and j < count[0]:
            if wp.length(x[j] - xi) < radius:
                if k < max_neighbors:
                    neighbor_index[i, k] = j
                k += 1
    neighbor_count[i] = k


@wp.struct
class NeighborList:
    """Neighbours of one step, shared by all its pair passes (Verlet list with a skin).

    Built once per step on the positions x(t) at the step's start: for every particle i, the
    slots j it sees (:func:`.common.sees`) with |x_j - x_i| < radius + skin, where radius is the
    largest influence radius of the model, go to ``index[k, i]`` (column-major: the k-th
    neighbours of consecutive particles are adjacent in memory) and their number to ``count[i]``.
    Dummy particles get an empty list (they have no sums of their own). The passes that use it
    (viscosity on x(t); number density, p_hat and pressure gradient on x*; the collision pass
    queries the grid with its own small radius) each sum over a subset of those pairs within at
    most ``radius`` - skin. On positions moved from the build positions by d_i, a pair (i, j)
    within that radius was within radius at the build if |d_i| + |d_j| <= skin, so i's list holds
    all its pairs if

        |d_i| + D <= skin,    D = max_j |d_j|     (the per-particle validity test).

    ``ok[0]`` is 1 while D <= skin / 2 (every list holds: set at each step's build, where the
    x(t) passes find D <= skin / 2 or a fresh list); :func:`check_neighbor_list` on x* writes D
    to ``dmax[0]`` and sets ``ok[0]`` = 0 when D is larger. Then each particle tests itself
    (:func:`listed`): one fast particle sends itself and the particles near the skin to the grid,
    not every particle. A particle with more than ``max_neighbors`` neighbours keeps its true
    count and is always handled by the grid. So the list changes which candidates are visited,
    never the set of pairs summed. ``use`` = 0 disables it.
    """

    use: int
    lazy: int  # 1: rebuild only when a particle has moved more than half the skin since the last build
    max_neighbors: int
    radius: float  # list radius: the largest influence radius plus the skin (m)
    half_skin: float  # the largest displacement from the build positions the list stays valid for (m)
    count: wp.array(dtype=wp.int32)
    index: wp.array2d(dtype=wp.int32)
    x_ref: wp.array(dtype=wp.vec3)  # positions at the last build (m)
    ok: wp.array(dtype=wp.int32)  # 1: every particle's list holds for the passes on x* of this step
    dmax: wp.array(dtype=float)  # D, the largest displacement from the build positions found by the check on x* (m)
    stale: wp.array(dtype=wp.int32)  # 1: the next build must run
    fallbacks: wp.array(dtype=wp.int32)  # steps whose passes on x* had to take the grid
    builds: wp.array(dtype=wp.int32)  # builds so far


@wp.func
def listed(nbr: NeighborList, i: int, xi: wp.vec3):
    """Whether particle i, now at xi (the positions the list was last checked on), has all its
    neighbours in the list: the list holds for every particle (ok), or for i alone by the
    per-particle test |xi - x_ref_i| + D <= skin; and i's neighbours fit in it."""
    if nbr.use == 0:
        return False
    if nbr.count[i] > nbr.max_neighbors:
        return False
    if nbr.ok[0] != 0:
        return True
    return wp.length(xi - nbr.x_ref[i]) + nbr.dmax[0] <= 2.0 * nbr.half_skin


@wp.func
def listed_static(nbr: NeighborList, i: int, xi: wp.vec3, radius: float):
    """Whether particle i, now at xi, has in its list every particle that never moves (walls,
    dummies) within ``radius`` of xi: such a j was within radius + |xi - x_ref_i| of i at the build,
    so it is listed if that is at most the list radius (and i's neighbours fit in the list). For
    passes over the boundary only (kernels/wall_penetration.py), whatever the other particles did."""
    if nbr.use == 0:
        return False
    if nbr.count[i] > nbr.max_neighbors:
        return False
    return wp.length(xi - nbr.x_ref[i]) + radius <= nbr.radius


@wp.kernel
def build_neighbor_list(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    mem: Members,
    nbr: NeighborList,
):
    """nbr.index[:, i] = { j != i active of i's member : sees(i, j), |x_j - x_i| < nbr.radius }, x_ref = x;
    with nbr.lazy set, only when the list is stale (:func:`neighbor_list_built` then marks it fresh)."""
    i = wp.tid()
    if nbr.lazy != 0 and nbr.stale[0] == 0:
        return
    if i >= count[0]:
        return
    xi = particle_x[i]
    nbr.x_ref[i] = xi
    ki = particle_kind[i]
    if ki == DUMMY:  # dummies have no sums of their own
        nbr.count[i] = 0
        return
    bi = particle_body[i]
    rl = nbr.radius
    k = int(0)
    for j in wp.hash_grid_query(grid, grid_point(mem, i, xi), grid_reach(mem, rl)):
        rij = particle_x[j] - xi
        if not (wp.dot(rij, rij) < rl * rl) or j == i or j >= count[0]:
            continue
        if not same_member(mem, i, j):
            continue
        if not sees(ki, particle_kind[j], bi, particle_body[j]):
            continue
        if k < nbr.max_neighbors:
            nbr.index[k, i] = j
        k += 1
    nbr.count[i] = k


@wp.kernel
def neighbor_list_built(nbr: NeighborList):
    """One thread, after the build: count the previous step if its passes on x* fell back to the
    grid, count a build if one ran, and mark the list fresh and valid."""
    if nbr.ok[0] == 0:
        nbr.fallbacks[0] = nbr.fallbacks[0] + 1
    if nbr.lazy == 0 or nbr.stale[0] != 0:
        nbr.builds[0] = nbr.builds[0] + 1
    nbr.stale[0] = 0
    nbr.ok[0] = 1
    nbr.dmax[0] = 0.0


@wp.kernel
def check_neighbor_list(
    count: wp.array(dtype=wp.int32),
    invalidate: int,
    particle_kind: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    nbr: NeighborList,
):
    """nbr.stale = 1 if any particle is further than half the skin from where the list was built;
    with invalidate (the check on x*), also nbr.dmax = D, the largest such distance, and nbr.ok = 0
    if D > skin / 2 (the passes on these positions then test each particle: :func:`listed`). A
    non-finite position makes the list stale and no list hold for that particle, but adds nothing to
    D: every pair with it has a non-finite distance, which every pass rejects, so no other
    particle's list needs to hold it (with D = 1e30 instead, every particle of the step would query
    every grid cell: 25 s of one CPU pass at 3,000 particles). Removed particles, which no pass
    sums, are not checked."""
    i = wp.tid()
    if i >= count[0] or particle_kind[i] == REMOVED:
        return
    xi = particle_x[i]
    dx = xi - nbr.x_ref[i]
    d2 = wp.dot(dx, dx)
    if invalidate != 0:
        if d2 <= 1.0e30:
            wp.atomic_max(nbr.dmax, 0, wp.sqrt(d2))
        elif wp.isfinite(xi):  # finite but so far that d2 overflows: every list may miss it
            wp.atomic_max(nbr.dmax, 0, 1.0e30)
    if not (d2 <= nbr.half_skin * nbr.half_skin):
        nbr.stale[0] = 1
        if invalidate != 0:
            nbr.ok[0] = 0


@wp.kernel
def displacement_max(count: wp.array(dtype=wp.int32), x_from: wp.array(dtype=wp.vec3), x_to: wp.array(dtype=wp.vec3),
                     out: wp.array(dtype=float)):
    """out[0] = max(out[0], max_i |x_to_i - x_from_i|) over the active slots with a finite x_to_i
    (m; out zeroed before). A non-finite x_to_i adds nothing: every pair with it has a non-finite
    distance, rejected by every pass, so no query needs to reach it (the guard then removes it or
    stops the step); with it as 1e30, every particle of the step would query every grid cell. A
    finite x_to_i so far that the squared distance overflows gives 1e30 (every cell is visited)."""
    i = wp.tid()
    if i >= count[0]:
        return
    xt = x_to[i]
    dx = xt - x_from[i]
    d2 = wp.dot(dx, dx)
    if d2 <= 1.0e30:
        wp.atomic_max(out, 0, wp.sqrt(d2))
    elif wp.isfinite(xt):
        wp.atomic_max(out, 0, 1.0e30)
