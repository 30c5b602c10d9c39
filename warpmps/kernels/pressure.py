"""Explicit pressure from an equation of state (explicit / weakly compressible MPS).

Linear EMPS form (Oochi et al. 2010):  p_i = c^2 rho0 (n_i - n0) / n0
Tait form:                             p_i = rho0 c^2 / gamma [ (n_i / n0)^gamma - 1 ]

Free surface: a particle with n_i < beta n0 gets p_i = 0. Otherwise negative values (n_i < n0) are
set to zero unless ``allow_tension`` is on. Dummy particles carry no pressure.
"""

import warp as wp

from .common import DUMMY, MPSParams

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def pressure_eos(
    count: wp.array(dtype=wp.int32),
    params: MPSParams,
    particle_kind: wp.array(dtype=wp.int32),
    particle_n: wp.array(dtype=float),
    particle_p: wp.array(dtype=float),
):
    i = wp.tid()
    if i >= count[0]:
        return
    n = particle_n[i]
    p = float(0.0)
    if particle_kind[i] != DUMMY and n >= params.beta * params.n0:
        c2 = params.sound_speed * params.sound_speed
        if params.eos == 0:
            p = c2 * params.rho0 * (n - params.n0) / params.n0
        else:
            p = params.rho0 * c2 / params.tait_gamma * (wp.pow(n / params.n0, params.tait_gamma) - 1.0)
        if p < 0.0 and params.allow_tension == 0:
            p = 0.0
    particle_p[i] = p
