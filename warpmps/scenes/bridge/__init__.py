"""``bridge`` and ``bridge_small``: drift wood blocking a slab bridge (BRIEF sections 7-9).

The scene in four modules: this one (parameters and the Scene classes), ``geometry`` (lengths on
the lattice and the cell classification, from :class:`warpmps.geometry.Box` primitives),
``physics`` (bed angle, gravity, inflow velocity), ``build`` (particles, logs, gauges, emitters)
and ``fates`` (each log's fate).

Geometry (Fig. 1 of the paper; every length a parameter, at prototype scale, multiplied by
``scale`` when built). The model works in the channel frame: x downstream along the bed, y across
(the channel spans 0 <= y < width), z normal to the bed; the slope enters through gravity,
g = |g| (sin theta, 0, -cos theta), theta = atan(slope). "Horizontal" and "vertical" outputs are
rotated back to world axes.

- Channel: ``channel_length`` x ``width``, bed z = 0. Side walls ``upstream_wall_height`` high up to
  ``road_start``; from there to the end the side walls stop at ``bank_height`` and roads (fixed
  beds with the channel's slope, ``road_width`` wide, an outer parapet ``parapet_height`` high)
  join their tops. The paper gives neither side-wall height nor road width: the deck underside
  height (1.7 m) is taken for the bank, 1.0 m for the roads and parapets, 2.5 m for the upstream
  walls (taller, so that water backing up from the jam stays in the channel).
- Deck: a slab ``deck_thickness`` thick whose underside is ``deck_clearance`` above the bed, from
  ``deck_x`` to ``deck_x + deck_length`` (the paper does not give the deck's length along the
  stream: 1.0 m), across the channel and the roads. In the channel frame the deck is parallel to
  the bed; a horizontal deck would rise 0.02 m over its 1.0 m, a fifth of d0, below the lattice.
  Small wall particles (diameter ``small_ratio`` d0, contact only) sit at the centres of the
  lattice squares of its upstream face, so that the logs' small root particles cannot slip
  between the face's particles. ``piers`` > 0 adds that many piers (``pier_width`` wide) under the
  deck, spread evenly across the channel (the paper's outlook).
- Weir: ``weir_height`` high, ``weir_thickness`` long, at the downstream end. Past the end the
  water falls freely and is removed (the outflow) once below ``outflow_drop`` under the bed, or
  more than ``fall_length`` past the end. Water splashed out of the modelled region (over the
  parapets, or back past the inflow) is removed and counted the same way.
- Inflow: a soluble moving wall (kernels/inflow.py), ``buffer_layers`` lattice layers long,
  filling the depth upstream of x = 0, moving at U = Fr sqrt(g cos(theta) h) (Fr = ``froude``,
  h = ``depth``): q = U h per unit width (6.6 m^2/s at the defaults). The initial water fills the
  channel to the weir at depth h and moves at U.
- Logs (the paper's log, :class:`warpmps.bodies.LogParams`): released from x = ``feeder_x`` at
  ``feeder_rate`` per second from ``feeder_start``, ``log_count`` in all, roots downstream, their
  lowest particle ``feeder_gap`` above the still surface, the lateral position cycling through
  the 4 points (2k+1) width / 8 that split the width equally; ``jitter_position`` (m, uniform in
  x and y) and ``jitter_yaw`` (degrees, uniform) with ``seed`` perturb them; a log whose jittered position would
  reach into a side wall is moved across to touch it instead (a release into a wall throws the log out). Release times and
  poses are drawn when the scene is built, so the seed fixes them and a restart repeats them.
  A log waits while another log is in its footprint (when the jam reaches back to the feeder),
  and starts above the local water where the water has risen (kernels/feeder.py), so that it is
  never released into another log or into the water.

Heights (depth, bank, deck, weir) are rounded to the particle lattice (multiples of d0).

``bridge_small`` is the same physics Froude-scaled by 0.4 (lengths x 0.4, velocities and times x
sqrt 0.4, discharge per width x 0.4^1.5, feed rate / sqrt 0.4) at the same d0 = 0.1 m (so
the flow is 6 particles deep instead of 15, the deck clearance one particle, and the log trunk
2 x 2 particles), with a shorter channel (9 m prototype instead of 30: deck at 6 m, roads from
3 m, feeder at 1 m, discharge measured at 0.5 m), 10 logs, and the feeder starting at 0.8 s (prototype; 0.51 s in the model) so that the
inflow is seen alone first: it keeps Fr = 1.15 and the ratios of log size, clearance and depth (to the
lattice's resolution). It is a CPU-sized check of the mechanism, not a prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...bodies import LogParams
from ...config import ConfigError, check_choice, check_range
from .._common import ModuleScene

DESCRIPTION = "the paper's scene: logs in a steep stream (Fr 1.15) jam under a slab bridge (~250k particles, GPU)"
DESCRIPTION_SMALL = "bridge scene Froude-scaled by 0.4, shortened, 10 logs (CPU-sized, a few minutes)"


@dataclass(frozen=True)
class Params(LogParams):
    """Bridge scene at prototype scale (m, s); ``scale`` multiplies every length except d0.

    Times and rates are prototype values too, Froude-scaled when built: ``feeder_start`` x
    sqrt(scale), ``feeder_rate`` / sqrt(scale); the run settings (duration, output interval) are
    model time. Heights (depth, bank, deck, weir) are rounded to the particle lattice. x runs
    downstream along the bed from the inflow (x = 0), y across the channel, z normal to the bed.
    The log's fields (:class:`warpmps.bodies.LogParams`) keep their meaning; its lengths are
    prototype lengths, x scale.

    Attributes:
        d0 [m]: particle diameter, not scaled; at most depth * scale / 3. It is the lattice
            spacing of water, walls and logs.
        trunk_length [m]: trunk length of each log at prototype scale.
        trunk_diameter [m]: trunk diameter of each log at prototype scale.
        root_length [m]: root length of each log along its axis, at prototype scale; 0: no roots.
        scale: Froude scale factor of the model, multiplying every length except d0.
        channel_length [m]: channel length from the inflow (x = 0) to the downstream end.
        width [m]: channel width between the side walls.
        slope: bed slope tan(theta); it enters through gravity. The solver's gravity is
            g = 9.81 (sin theta, 0, -cos theta) unless gravity is set.
        depth [m]: depth h of the inflow and of the initial water.
        froude: Froude number Fr of the inflow, U = Fr sqrt(g cos(theta) h).
        buffer_layers: lattice layers of the inflow buffer (not scaled). The buffer of moving
            ``inflow`` particles fills the depth upstream of x = 0.
        road_start [m]: x where the roads begin and the side walls drop to bank_height.
        road_width [m]: width of each of the two roads, on the side-wall tops; 0: no roads.
        bank_height [m]: side-wall height from road_start on, the level of the roads. The paper
            does not give it: the deck underside height (1.7 m) is taken.
        parapet_height [m]: height of each road's outer parapet above the road.
        upstream_wall_height [m]: side-wall height upstream of road_start. It is taller than the
            bank, so that water backing up from the jam stays in the channel.
        deck_x [m]: x of the deck's upstream face; at least feeder_x. The deck must also end
            before the weir: deck_x <= channel_length - weir_thickness - deck_length.
        deck_length [m]: deck length along the stream (at least 2 d0 when built). The paper does
            not give it.
        deck_thickness [m]: thickness of the deck slab (at least 2 d0 when built).
        deck_clearance [m]: height of the deck underside above the bed; more than depth. It must
            stay above the depth also after both are rounded to the lattice.
        deck_small_particles: put small wall particles on the deck's upstream face. Their
            diameter is small_ratio d0, at the centres of the face's lattice squares (contact
            only), so that the logs' small root particles cannot slip through the face.
        piers: number of piers under the deck, evenly across the channel; 0: none. Piers are
            the paper's outlook; its scene has none.
        pier_width [m]: width of each pier across the channel (at least d0 when built).
        weir_height [m]: height of the weir at the downstream end; at most depth.
        weir_thickness [m]: length of the weir along the stream.
        outflow_drop [m]: water falling this far below the bed past the end is removed. The
            removed water (and whole logs, by their centre of mass) counts as outflow.
        fall_length [m]: water more than this past the end is removed (at least 3 d0 when
            built). Twice it is the guard's domain margin.
        feeder_x [m]: x where the logs are released, at most channel_length.
        feeder_rate [1/s]: logs released per second, at prototype scale.
        feeder_start [s]: time of the first log's release, at prototype scale.
        log_count: number of logs the feeder releases; 0: none.
        feeder_gap [m]: height of a released log's lowest particle above the still surface.
        jitter_position [m]: half-width of the uniform random release offset in x and y; 0: none.
            Drawn with ``seed`` when the scene is built. At most min(feeder_x, deck_x - feeder_x),
            so a release stays between the inflow and the deck.
        jitter_yaw [deg]: half-width of the uniform random yaw of a release; 0: none. Every yaw
            within it must leave the log narrower than the channel, whatever the seed (checked
            here, so that no seed of a sweep fails to build).
        seed: seed of the random release jitter. It fixes the release poses, so a restart
            repeats them.
        level_offset [m]: distance of the upstream level gauge from the deck face, at most deck_x.
            It is measured upstream, to the gauge window's centre.
        level_window [m]: length along the stream of the level gauges' windows. The discharge
            slab has this length too (at least 2 d0).
        downstream_offset [m]: distance of the downstream level gauge past the deck. It is
            measured from the deck's downstream face to the gauge window's centre.
        discharge_x [m]: x of the discharge section and inflow level gauge, <= channel_length.
            The Froude number is measured there too.
        range_length [m]: reach upstream of the deck face where logs count as blocking, <= deck_x.
            Log particles there give ``projected_area_ratio`` and ``logs_in_range``.
        capacity_factor: particle capacity over the initial particle count. The log particles,
            half a second of inflow and 1024 particles are added on top.
        deck_force_average: the filter of the ``deck_force`` series: ``"instant"`` (the force
            at each output time) or ``"interval"`` (its time average over each output interval:
            one more pass a step, and a sweep's members then run one at a time, not batched).
    """

    scale: float = 1.0
    channel_length: float = 30.0
    width: float = 3.0
    slope: float = 0.02
    depth: float = 1.5
    froude: float = 1.15
    buffer_layers: int = 4
    road_start: float = 10.0
    road_width: float = 1.0
    bank_height: float = 1.7
    parapet_height: float = 1.0
    upstream_wall_height: float = 2.5
    deck_x: float = 20.0
    deck_length: float = 1.0
    deck_thickness: float = 0.4
    deck_clearance: float = 1.7
    deck_small_particles: bool = True
    piers: int = 0
    pier_width: float = 0.3
    weir_height: float = 0.2
    weir_thickness: float = 0.3
    outflow_drop: float = 0.5
    fall_length: float = 1.5
    feeder_x: float = 2.0
    feeder_rate: float = 2.86
    feeder_start: float = 0.0
    log_count: int = 28
    feeder_gap: float = 0.05
    jitter_position: float = 0.0
    jitter_yaw: float = 0.0
    seed: int = 0
    level_offset: float = 1.0
    level_window: float = 0.4
    downstream_offset: float = 0.3
    discharge_x: float = 1.0
    range_length: float = 2.0
    capacity_factor: float = 1.5
    deck_force_average: str = "instant"

    def _log_scale(self) -> float:
        """The log is built at scale (build._log): LogParams checks its sizes against d0 / scale."""
        check_range("scale", self.scale, 0.0, 10.0, lo_open=True)
        return float(self.scale)

    def __post_init__(self):
        super().__post_init__()
        check_range("scale", self.scale, 0.0, 10.0, lo_open=True)
        check_range("channel_length", self.channel_length, 0.0, None, lo_open=True)
        check_range("width", self.width, 0.0, None, lo_open=True)
        check_range("slope", self.slope, 0.0, 0.5)
        check_range("depth", self.depth, 0.0, None, lo_open=True)
        check_range("froude", self.froude, 0.0, 5.0, lo_open=True)
        check_range("buffer_layers", self.buffer_layers, 3, 20)
        check_range("road_start", self.road_start, 0.0, self.channel_length, set_by="at most channel_length")
        check_range("road_width", self.road_width, 0.0, None)
        check_range("bank_height", self.bank_height, self.depth, None, set_by="at least depth")
        check_range("parapet_height", self.parapet_height, 0.0, None)
        check_range("upstream_wall_height", self.upstream_wall_height, self.depth, None, set_by="at least depth")
        check_range("feeder_x", self.feeder_x, 0.0, self.channel_length, set_by="at most channel_length")  # before deck_x, whose range starts at it
        check_range("deck_x", self.deck_x, self.feeder_x, self.channel_length - self.weir_thickness - self.deck_length,
                    set_by=f"from feeder_x = {self.feeder_x!r} to channel_length - weir_thickness - deck_length")
        check_range("deck_length", self.deck_length, 0.0, None, lo_open=True)
        check_range("deck_thickness", self.deck_thickness, 0.0, None, lo_open=True)
        check_range("deck_clearance", self.deck_clearance, self.depth, None, lo_open=True, set_by=f"above depth = {self.depth!r}")
        check_range("piers", self.piers, 0, 10)
        if self.piers:
            check_range("pier_width", self.pier_width, 0.0, self.width, lo_open=True, set_by="below width")
        else:  # no pier: its width is unused (a flume narrower than the default pier)
            check_range("pier_width", self.pier_width, 0.0, None, lo_open=True)
        if self.piers and not self.piers * self.pier_width < self.width:
            raise ConfigError(f"pier_width = {self.pier_width!r} m with piers = {self.piers!r}: the piers span {self.piers * self.pier_width:.4g} m "
                              f"of the {self.width!r} m channel and would close it; allowed pier_width < width / piers = {self.width / self.piers:.4g} m")
        check_range("weir_height", self.weir_height, 0.0, self.depth, set_by="at most depth")
        check_range("weir_thickness", self.weir_thickness, 0.0, None, lo_open=True)
        check_range("outflow_drop", self.outflow_drop, 0.0, None, lo_open=True)
        check_range("fall_length", self.fall_length, 0.0, None, lo_open=True)
        check_range("feeder_rate", self.feeder_rate, 0.0, None, lo_open=True)
        check_range("feeder_start", self.feeder_start, 0.0, None)
        check_range("log_count", self.log_count, 0, 10000)
        check_range("feeder_gap", self.feeder_gap, 0.0, None)
        check_range("jitter_position", self.jitter_position, 0.0, min(self.feeder_x, self.deck_x - self.feeder_x),
                    set_by=f"at most min(feeder_x, deck_x - feeder_x) with feeder_x = {self.feeder_x!r}, deck_x = {self.deck_x!r}")
        check_range("jitter_yaw", self.jitter_yaw, 0.0, 180.0)
        check_range("level_offset", self.level_offset, 0.0, self.deck_x, set_by=f"at most deck_x = {self.deck_x!r}")
        check_range("level_window", self.level_window, 0.0, None, lo_open=True)
        check_range("downstream_offset", self.downstream_offset, 0.0, None)
        check_range("discharge_x", self.discharge_x, 0.0, self.channel_length, set_by="at most channel_length")
        check_range("range_length", self.range_length, 0.0, self.deck_x, lo_open=True, set_by=f"at most deck_x = {self.deck_x!r}")
        check_range("capacity_factor", self.capacity_factor, 1.0, 10.0)
        check_choice("deck_force_average", self.deck_force_average, ("instant", "interval"))
        check_range("d0", self.d0, 0.0, self.depth * self.scale / 3.0, lo_open=True, set_by="at most depth * scale / 3")  # at least 3 particles over the scaled depth
        check_range("seed", self.seed, 0, None)  # numpy's generators take no negative seed
        g = Geometry(self)  # the checks on lattice-rounded lengths (deck above the water, deck before the weir), before any work
        if self.log_count > 0 and self.jitter_yaw > 0:
            from .build import check_release_yaw

            check_release_yaw(self, g)


SMALL_DEFAULTS = {"scale": 0.4, "channel_length": 9.0, "road_start": 3.0, "deck_x": 6.0, "log_count": 10, "feeder_start": 0.8,
                  "feeder_x": 1.0, "discharge_x": 0.5}
"""bridge_small: Froude-scaled by 0.4 and shortened (see the module docstring)."""

SOLVER_DEFAULTS = {"gravity_ramp": 0.0}
RUN_DEFAULTS = {"duration": 10.0, "output_interval": 0.05}
RUN_DEFAULTS_SMALL = {"duration": 3.6, "output_interval": 0.05}

__all__ = ["BRIDGE", "BRIDGE_SMALL", "DESCRIPTION", "DESCRIPTION_SMALL", "FATES", "RUN_DEFAULTS", "RUN_DEFAULTS_SMALL",
           "SMALL_DEFAULTS", "SOLVER_DEFAULTS", "Bridge", "BridgeSmall", "Geometry", "Params", "_g_normal", "build", "classify",
           "inflow_velocity", "log_fates", "reference_speed", "slope_angle", "solver_defaults_for"]
"""This module's names and those it takes from its parts (the Scene's build, reference_speed and
solver_defaults_for among them: :class:`ModuleScene` reads them from here)."""

from .build import build  # noqa: E402,F401
from .fates import FATES, log_fates  # noqa: E402,F401
from .geometry import Geometry, classify  # noqa: E402,F401
from .physics import _g_normal, inflow_velocity, reference_speed, slope_angle, solver_defaults_for  # noqa: E402,F401


class Bridge(ModuleScene, module=__name__):
    name = "bridge"


class BridgeSmall(Bridge):
    name = "bridge_small"
    description = DESCRIPTION_SMALL
    param_defaults = SMALL_DEFAULTS
    run_defaults = RUN_DEFAULTS_SMALL


BRIDGE = Bridge()
BRIDGE_SMALL = BridgeSmall()

