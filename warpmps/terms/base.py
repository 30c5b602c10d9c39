"""What a term of the step is: :class:`Term`, and the helpers its module uses."""

from __future__ import annotations

from dataclasses import dataclass

from ..launch import launch


@dataclass(frozen=True)
class Term:
    """One stage of the step, declared by the module that owns its kernel.

    name: the stage's name in ``sim.stages``. needed(solver) -> bool: whether the scene's step has
    it. make(solver) -> run: called once when the step is assembled (after the buffers exist),
    returns the callable that launches the stage (no allocation, no host sync). reads / writes:
    the buffer names (:mod:`warpmps.buffers`) it reads and writes, a tuple or a callable
    (solver) -> tuple. modules: the Warp modules of its kernels (loaded before the first step), or a
    callable (solver) -> tuple.
    buffers: Buffer specs of buffers only this term's module declares. options: a frozen
    dataclass of the term's own settings, filled from ``SolverConfig.term_options[name]``.
    """

    name: str
    needed: object
    make: object
    reads: object = ()
    writes: object = ()
    modules: tuple = ()
    buffers: tuple = ()
    options: object = None

    def reads_of(self, solver):
        return tuple(self.reads(solver) if callable(self.reads) else self.reads)

    def writes_of(self, solver):
        return tuple(self.writes(solver) if callable(self.writes) else self.writes)

    def modules_of(self, solver):
        return tuple(self.modules(solver) if callable(self.modules) else self.modules)


def always(solver):
    return True


def struct(cls, **values):
    """An instance of the Warp struct cls with the given fields."""
    s = cls()
    for k, v in values.items():
        setattr(s, k, v)
    return s


_ZERO_SLACK = {}


def zero_slack(device):
    """A float [1] array holding 0: the grid slack of a pass whose grid was built on its own
    positions (one per device, made on first use: the Solver makes it before any step)."""
    key = str(device)
    if key not in _ZERO_SLACK:
        import warp as wp

        _ZERO_SLACK[key] = wp.zeros(1, dtype=float, device=device)
    return _ZERO_SLACK[key]


def launch_pairs(model, kernel, grid, nbr, outputs, **inputs):
    """Launches a pair pass (a kernel of :func:`..kernels.pair_loop.pair_kernel`) over the model's
    capacity on its device: ``inp`` holds the given fields, with ``params`` (the model's MPSParams
    unless given) and ``props`` (the particle record) filled in; ``outputs`` are the fields of
    ``out``. nbr: the step's neighbour list, or None for the hash grid alone. A pass with a
    ``grid_slack`` input (pair_kernel(slack=True)) that is not given one reads 0: the grid was
    built on the positions it sums over."""
    inputs.setdefault("params", model.params)
    if "grid_slack" in kernel.pair_inputs.vars and inputs.get("grid_slack") is None:
        inputs["grid_slack"] = zero_slack(model.device)
    inp = struct(kernel.pair_inputs, props=model.particles, **inputs)
    launch(kernel, model.capacity, [grid.id, model.members, model.nbr(nbr), inp], [struct(kernel.pair_outputs, **outputs)], model.device)


def with_list(solver, *names):
    """names, plus the neighbour list when the step has one (the pair passes read it)."""
    return names + (("neighbors",) if solver.neighbors.use else ())
