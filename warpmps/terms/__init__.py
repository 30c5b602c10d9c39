"""The terms of the step, one module per physical term (or per group of stages of one kernel file).

Each module owns the launches of its kernels (:mod:`warpmps.kernels`), declares its stages as
:class:`~warpmps.terms.base.Term` objects (name, when the scene needs it, the buffers it reads and
writes, its kernel modules, its stage factory), and keeps the launch functions the tests call. The
step's order is :data:`warpmps.solver.STEP`; docs/architecture.md has the table and how to add a
term.
"""
