"""Escapes: water particles that left the domain or went non-finite, removed instead of stopping the run.

The guard (:mod:`.guard`, with ``on_escape = "remove"``) flags each escaping water particle i
(e_i = 1) and counts them. Then

    ``escape_check`` (one thread): a step with more than ``burst`` escapes is a blow-up, not a
        splash: the guard trips with the key of the lowest escaping slot (its cause and slot);
        otherwise the tallies are reset for the next step;
    ``escape_remove`` (after the commit): every flagged particle becomes ``removed`` (parked
        far below the domain, see :mod:`.outflow`), counted as removed water and as an escape,
        and its mass m_i = rho_i V_i (kg) is added to the escaped mass.

Nothing is removed in a step the guard stopped (the state stays the last good one).
"""

import warp as wp

from .common import N_COUNTERS, NO_TRIP
from .inflow import C_ESCAPED, C_FLUID_REMOVED
from .outflow import remove_particle
from .particles import ParticleState, Particles

wp.set_module_options({"enable_backward": False})  # forward only: nothing differentiates the step; adjoints would double compile time


@wp.kernel
def escape_check(burst: int, escape_tally: wp.array(dtype=wp.int32), guard_key: wp.array(dtype=wp.int32)):
    """More than ``burst`` escapes in the step (escape_tally[2 m], per member m of a batch, one
    simulation: m = 0): guard_key = min(guard_key, that member's lowest escaping key,
    escape_tally[2 m + 1]). The tallies are kept after a trip (the guard's report reads them)
    and reset otherwise."""
    members = escape_tally.shape[0] / 2
    for m in range(members):
        if escape_tally[2 * m] > burst:
            wp.atomic_min(guard_key, 0, escape_tally[2 * m + 1])
    if guard_key[0] == NO_TRIP:
        for m in range(members):
            escape_tally[2 * m] = 0
            escape_tally[2 * m + 1] = NO_TRIP


@wp.kernel
def escape_remove(
    count: wp.array(dtype=wp.int32),
    guard_key: wp.array(dtype=wp.int32),
    park_spacing: float,
    particle_escape: wp.array(dtype=wp.int32),
    props: Particles,
    state: ParticleState,
    counters: wp.array(dtype=wp.int32),
    escaped_mass: wp.array(dtype=wp.float64),
):
    """Removes the flagged particles of a committed step; escaped_mass[m] += rho_i V_i (kg) for
    i's member m (0 outside a batch)."""
    i = wp.tid()
    if i >= count[0] or guard_key[0] != NO_TRIP or particle_escape[i] == 0:
        return
    m = props.member[i]
    wp.atomic_add(escaped_mass, m, wp.float64(props.density[i] * props.volume[i]))
    wp.atomic_add(counters, m * N_COUNTERS + C_FLUID_REMOVED, 1)
    wp.atomic_add(counters, m * N_COUNTERS + C_ESCAPED, 1)
    remove_particle(props, state, i, park_spacing, counters)
