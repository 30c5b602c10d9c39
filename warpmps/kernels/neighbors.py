"""Neighbour lists from the hash grid, for checks and diagnostics.

The solver's passes query ``wp.HashGrid`` directly; this kernel writes, for every active particle,
the indices of all other active particles with |x_j - x_i| < radius into a padded list, so that a
test can compare the grid's answer with brute force.
"""

import warp as wp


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
    """Neighbours shared by the passes of one step on the same positions (x*).

    The number-density pass (eq. 8) writes, for every particle i, the slots j it sums over (every
    j it sees with |x_j - x_i| < query_radius, the largest radius of the model) into
    ``index[k, i]`` (column-major: the k-th neighbours of consecutive particles are adjacent in
    memory) and their number into ``count[i]``. The passes that follow on the same positions (p_hat,
    body pressure, pressure gradient) iterate over that list instead of the hash grid's cells:
    every pair they need is in it, since each sums over a subset of those pairs within a radius
    no larger than query_radius. A particle with more than ``max_neighbors`` neighbours keeps its
    true count and those passes query the hash grid for it instead, so the answer never depends
    on the list's size. ``use`` = 0 disables the list (the passes query the grid).
    """

    use: int
    max_neighbors: int
    count: wp.array(dtype=wp.int32)
    index: wp.array2d(dtype=wp.int32)


@wp.func
def listed(nbr: NeighborList, i: int):
    """Whether particle i's neighbours are all in the list."""
    return nbr.use != 0 and nbr.count[i] <= nbr.max_neighbors
