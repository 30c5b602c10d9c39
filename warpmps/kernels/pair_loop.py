"""The neighbour loop of the pair passes, written once.

Every pair pass of the step sums, for each active particle i, a term over the particles j within
a radius of it: number density (eq. 8), p_hat, the pressure gradient (eq. 2), viscosity (eq. 3-4),
collision, body pressure, and the solid contact passes (contact count, contact, friction). They
differ only in what they do per i and per pair; :func:`pair_kernel` writes the loop and its pair
filter once and makes a kernel of a pass from its three Warp functions:

    s = begin(inp, out, i)           per active particle: a struct ``s`` with at least the fields
                                     ``x`` (vec3, m: the query centre), ``radius`` (float, m) and
                                     ``skip`` (int: 1 when ``begin`` has written i's result itself)
    s = pair(inp, s, i, j, r_ij, r2) for every candidate j != i, j < count, with
                                     r_ij = x_j - x_i and r2 = |r_ij|^2 < radius^2
    finish(inp, out, s, i)           writes i's result

``inp`` (a struct with at least ``count``, the active count [1], and ``x``, the positions [capacity]
the candidates are read from) and ``out`` (a struct of output arrays) are the pass's own. The
candidates are the step's neighbour list where it holds all of i's neighbours
(:func:`.neighbors.listed`), else the hash grid's cells within ``radius``; the list changes which
candidates are visited, never the set of pairs summed, and the order of a sum is the order of
the candidates (so results are those of the loops each pass used to write out). The distance is
tested first, as ``not (r2 < radius^2)``: most grid candidates are out of range and are rejected
after reading one position, and a non-finite distance is rejected too.
"""

import warp as wp

from .neighbors import Members, NeighborList, grid_point, grid_reach, listed, same_member


def pair_kernel(name, inputs, outputs, state, begin, pair, finish, inactive=None, use_list=True, only=None, covered=None, slack=False):
    """The kernel ``name(grid, mem, nbr, inp, out)`` of a pair pass (see the module docstring), over
    one thread per particle slot; inputs, outputs and state are the struct types of ``inp``,
    ``out`` and ``s``. inactive(inp, out, i), if given, runs for the slots i >= count
    (e.g. to pass them through); use_list=False: always the hash grid (``nbr`` unused);
    only: a particle kind (e.g. ``common.FLUID``): the pass runs for particles of that kind alone
    (the others are left as they are; ``inp.props`` is the particle record); covered: a Warp
    function (nbr, i, x_i, radius) -> bool deciding when i's list holds all its candidates, for a
    pass with its own rule (default :func:`.neighbors.listed`); slack: the hash grid was built on
    other positions than ``inp.x``, each within ``inp.grid_slack[0]`` (m) of them, and the grid
    query is widened by that much (a candidate within the radius now was within radius + slack of
    the query centre where the grid holds it), so a grid built earlier in the step serves the pass.
    ``mem`` (:class:`.neighbors.Members`): in a batch, the grid holds each member at its offset
    and a grid candidate of another member is skipped (the list holds i's member alone)."""

    @wp.func
    def visit(inp: inputs, s: state, i: int, j: int, n: int):
        rij = inp.x[j] - s.x
        r2 = wp.dot(rij, rij)
        if not (r2 < s.radius * s.radius) or j == i or j >= n:
            return s
        return pair(inp, s, i, j, rij, r2)

    def kernel(grid: wp.uint64, mem: Members, nbr: NeighborList, inp: inputs, out: outputs):
        i = wp.tid()
        n = inp.count[0]
        if i >= n:
            if wp.static(inactive is not None):
                inactive(inp, out, i)
            return
        if wp.static(only is not None):
            if inp.props.kind[i] != wp.static(only):
                return
        s = begin(inp, out, i)
        if s.skip != 0:
            return
        if wp.static(use_list):
            on_list = False
            if wp.static(covered is None):
                on_list = listed(nbr, i, s.x)
            else:
                on_list = covered(nbr, i, s.x, s.radius)
            if on_list:
                for k in range(nbr.count[i]):
                    s = visit(inp, s, i, nbr.index[k, i], n)
                finish(inp, out, s, i)
                return
        reach = s.radius
        if wp.static(slack):
            reach = s.radius + inp.grid_slack[0]
        for j in wp.hash_grid_query(grid, grid_point(mem, i, s.x), grid_reach(mem, reach)):
            if same_member(mem, i, j):
                s = visit(inp, s, i, j, n)
        finish(inp, out, s, i)

    kernel.__name__ = kernel.__qualname__ = name
    k = wp.kernel(kernel, module="unique", module_options={"enable_backward": False})  # forward only, as every kernel module
    k.pair_inputs, k.pair_outputs = inputs, outputs  # the struct types of inp and out (read by terms.base.launch_pairs)
    return k
