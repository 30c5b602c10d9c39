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
fields the loop reads are declared here once: a pass makes its ``inp`` struct with
:func:`pair_inputs` and its ``s`` struct with :func:`pair_sum`, and begins ``s`` with :func:`start`. The
candidates are the step's neighbour list where it holds all of i's neighbours
(:func:`.neighbors.listed`), else the hash grid's cells within ``radius``; the list changes which
candidates are visited, never the set of pairs summed, and the order of a sum is the order of
the candidates (so results are those of the loops each pass used to write out). The distance is
tested first, as ``not (r2 < radius^2)``: most grid candidates are out of range and are rejected
after reading one position, and a non-finite distance is rejected too.
"""

from typing import Any

import warp as wp

from .neighbors import Members, NeighborList, grid_point, grid_reach, listed, same_member
from .particles import Particles


def _with_fields(cls, first, last=None):
    """The Warp struct of ``cls`` with the fields ``first`` put before its own and ``last`` after."""
    own = dict(cls.__dict__.get("__annotations__", {}))
    clash = (set(first) | set(last or {})) & set(own)
    if clash:
        raise TypeError(f"{cls.__name__}: the pair loop declares {sorted(clash)} itself")
    cls.__annotations__ = {**first, **own, **(last or {})}
    return wp.struct(cls)


def pair_inputs(cls=None, *, slack=True):
    """Class decorator making the Warp struct ``inp`` of a pair pass, with the fields every pass
    reads put first: ``count`` (int32 [1], the active particles), ``props`` (:class:`.Particles`,
    the particle record: kind, body, diameter, volume, ...) and ``x`` (vec3 [capacity], m: the
    positions the candidates are read from), then the pass's own fields, then (``slack=True``, for
    ``pair_kernel(slack=True)``) ``grid_slack`` (float [1], m: how far x may be from the
    positions the hash grid holds)."""

    def make(c):
        return _with_fields(c, {"count": wp.array(dtype=wp.int32), "props": Particles, "x": wp.array(dtype=wp.vec3)},
                            {"grid_slack": wp.array(dtype=float)} if slack else None)

    return make if cls is None else make(cls)


def pair_sum(cls=None, *, filtered=True):
    """Class decorator making the Warp struct ``s`` of a pair pass (its per-particle state), with
    the fields the loop reads put first: ``x`` (vec3, m: the query centre), ``radius`` (float,
    m: the query radius) and ``skip`` (int: 1 when ``begin`` wrote i's result itself), and
    (``filtered=True``) i's ``kind`` and ``body`` (int), which the pair filters read; then the
    pass's own fields. :func:`start` fills kind, body and skip."""

    def make(c):
        first = {"x": wp.vec3, "radius": float, "skip": int}
        if filtered:
            first.update({"kind": int, "body": int})
        return _with_fields(c, first)

    return make if cls is None else make(cls)


@wp.func
def start(s: Any, props: Particles, i: int):
    """``s`` (a :func:`pair_sum` struct with kind and body) with particle i's kind and body and skip 0."""
    t = s
    t.kind = props.kind[i]
    t.body = props.body[i]
    t.skip = 0
    return t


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
