"""Neighbour lists from the hash grid.

``collect_neighbors`` writes, for every active particle, the indices of all other active particles
with |x_j - x_i| < radius into a padded list, so that a test can compare the grid's answer with
brute force. :class:`NeighborList` is the list the solver's passes share within a step.
"""

import warp as wp

from .common import DUMMY, REMOVED, sees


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
    most ``radius``, on positions that have moved from x(t) by at most half the skin: ``ok[0]`` is set
    to 1 at the build and to 0 by :func:`check_neighbor_list` as soon as any particle has moved
    further, and from then on the passes query the hash grid instead. A particle with more than
    ``max_neighbors`` neighbours keeps its true count and is always handled by the grid. So the
    list changes which candidates are visited, never the set of pairs summed. ``use`` = 0
    disables it.
    """

    use: int
    lazy: int  # 1: rebuild only when a particle has moved more than half the skin since the last build
    max_neighbors: int
    radius: float  # list radius: the largest influence radius plus the skin (m)
    half_skin: float  # the largest displacement from the build positions the list stays valid for (m)
    count: wp.array(dtype=wp.int32)
    index: wp.array2d(dtype=wp.int32)
    x_ref: wp.array(dtype=wp.vec3)  # positions at the last build (m)
    ok: wp.array(dtype=wp.int32)  # 1: the list holds for the passes on x* of this step
    stale: wp.array(dtype=wp.int32)  # 1: the next build must run
    fallbacks: wp.array(dtype=wp.int32)  # steps whose passes on x* had to take the grid
    builds: wp.array(dtype=wp.int32)  # builds so far


@wp.func
def listed(nbr: NeighborList, i: int):
    """Whether particle i's neighbours are all in a valid list."""
    if nbr.use == 0:
        return False
    return nbr.ok[0] != 0 and nbr.count[i] <= nbr.max_neighbors


@wp.kernel
def build_neighbor_list(
    grid: wp.uint64,
    count: wp.array(dtype=wp.int32),
    particle_kind: wp.array(dtype=wp.int32),
    particle_body: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    nbr: NeighborList,
):
    """nbr.index[:, i] = { j != i active : sees(i, j), |x_j - x_i| < nbr.radius }, x_ref = x;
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
    for j in wp.hash_grid_query(grid, xi, rl):
        rij = particle_x[j] - xi
        if not (wp.dot(rij, rij) < rl * rl) or j == i or j >= count[0]:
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


@wp.kernel
def check_neighbor_list(
    count: wp.array(dtype=wp.int32),
    invalidate: int,
    particle_kind: wp.array(dtype=wp.int32),
    particle_x: wp.array(dtype=wp.vec3),
    nbr: NeighborList,
):
    """nbr.stale = 1 (and, with invalidate, nbr.ok = 0: the passes on these positions take the
    grid) if any particle is further than half the skin from where the list was built. A
    non-finite position counts as too far; removed particles, which no pass sums, are not checked."""
    i = wp.tid()
    if i >= count[0] or particle_kind[i] == REMOVED:
        return
    dx = particle_x[i] - nbr.x_ref[i]
    if not (wp.dot(dx, dx) <= nbr.half_skin * nbr.half_skin):
        nbr.stale[0] = 1
        if invalidate != 0:
            nbr.ok[0] = 0
