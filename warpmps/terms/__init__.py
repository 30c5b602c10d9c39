"""The terms of the step, one module per physical term (or per group of stages of one kernel file).

Each module owns the launches of its kernels (:mod:`warpmps.kernels`), declares its stages as
:class:`~warpmps.terms.base.Term` objects (name, when the scene needs it, the buffers it reads and
writes, its kernel modules, its stage factory), and keeps the launch functions the tests call. The
step's order is :data:`warpmps.solver.STEP`; docs/architecture.md has the table and how to add a
term. The launch functions of every term are re-exported here (``terms.launch_viscosity``, ...).
"""

from .body_pressure import launch_body_pressure
from .clock import launch_compute_dt
from .collision import launch_collision
from .contact import body_arrays, contact_params, launch_contact, launch_contact_count
from .damping import launch_damping
from .friction import launch_friction
from .guard import launch_guard, launch_speed_maximum
from .integration import launch_advance_clock, launch_body_commit, launch_commit, launch_corrector, launch_predictor
from .neighbors import launch_build_neighbor_list, launch_check_neighbor_list, launch_collect_neighbors, neighbor_list, no_neighbor_list
from .number_density import launch_number_density
from .pressure import launch_pressure
from .pressure_gradient import launch_pressure_gradient
from .pressure_min import launch_pressure_min
from .rigid import launch_rigid_scatter, launch_rigid_sum, launch_rigid_update
from .shifting import launch_shifting
from .viscosity import launch_viscosity

__all__ = [
    "launch_body_pressure",
    "launch_compute_dt",
    "launch_collision",
    "body_arrays",
    "contact_params",
    "launch_contact",
    "launch_contact_count",
    "launch_damping",
    "launch_friction",
    "launch_guard",
    "launch_speed_maximum",
    "launch_advance_clock",
    "launch_body_commit",
    "launch_commit",
    "launch_corrector",
    "launch_predictor",
    "launch_build_neighbor_list",
    "launch_check_neighbor_list",
    "launch_collect_neighbors",
    "neighbor_list",
    "no_neighbor_list",
    "launch_number_density",
    "launch_pressure",
    "launch_pressure_gradient",
    "launch_pressure_min",
    "launch_rigid_scatter",
    "launch_rigid_sum",
    "launch_rigid_update",
    "launch_shifting",
    "launch_viscosity",
]
