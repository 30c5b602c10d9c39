"""Each log's fate in the bridge scene (``/bodies/fate``)."""

from __future__ import annotations

import math
import warnings

import numpy as np

from .geometry import Geometry

FATES = ("not released", "passed under the bridge", "held at the bridge", "on a road", "in the channel upstream")


def log_fates(sim, g: Geometry, U, log_length, scale=1.0, window=0.5, first_release=None):
    """Each log's fate at the current time (strings of FATES):
    not released; passed under the bridge (centre of mass downstream of the deck, or removed at
    the outflow); on a road (centre of mass outside the channel's width, above the bank top minus
    half a d0); held at the bridge (centre of mass within a log length plus 1 m (x scale) of the
    deck face, and its mean speed over the last ``window`` seconds (x sqrt scale) of samples below
    0.3 U); in the channel upstream (the rest). When no log has been released yet, a warning
    says when the feeder releases the first (``first_release``, s), so an empty blockage is not
    mistaken for a result."""
    from ...state import COUNTERS

    released = int(sim.state.counters.numpy()[COUNTERS["logs_released"]])
    st = sim.body_state()
    n = sim.particle_count
    body = sim.model.particle_body.numpy()[:n]
    has = np.bincount(body[body >= 0], minlength=sim.model.body_count) > 0
    t = np.asarray(sim.series["time"])
    pos = sim.bodies_array("position") if len(sim.bodies["position"]) else st["position"][None]
    w = window * math.sqrt(scale)
    j0 = int(np.searchsorted(t, t[-1] - w)) if len(t) > 1 else 0
    span = max(t[-1] - t[j0], 1e-9) if len(t) > 1 else 1e-9
    out = []
    for k in range(sim.model.body_count):
        c = st["position"][k]
        mean_speed = np.linalg.norm(pos[-1, k] - pos[j0, k]) / span if len(t) > 1 and t[-1] - t[j0] > 0 else np.linalg.norm(st["velocity"][k])
        if k >= released:
            out.append(FATES[0])
        elif not has[k] or c[0] >= g.deck_x + g.deck_len:
            out.append(FATES[1])
        elif (c[1] < 0 or c[1] >= g.W) and c[2] > g.bank - 0.5 * g.d:
            out.append(FATES[3])
        elif c[0] >= g.deck_x - (log_length + 1.0 * scale) and mean_speed < 0.3 * U:
            out.append(FATES[2])
        else:
            out.append(FATES[4])
    if out and released == 0:
        when = f"the feeder releases the first at t = {first_release:.3g} s (feeder_start x sqrt(scale)); " if first_release is not None else ""
        warnings.warn(f"no log has been released yet at t = {sim.time:.3g} s: {when}every fate is 'not released' and the blockage "
                      "series are zero; run longer to see the logs", stacklevel=3)
    return out


