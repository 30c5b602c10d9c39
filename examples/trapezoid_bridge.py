"""A trapezoidal channel with two round piers under a deck loaded from a USD mesh.

A user scene for warpmps (no built-in case covers it). Run it:

    warpmps run examples/trapezoid_bridge.py --device cpu --duration 0.2
    warpmps run examples/trapezoid_bridge.py --set log_count=4 --set duration=6 --device cuda

The channel (in its own frame: x downstream along the bed, y across, z normal to the bed; the
slope enters through gravity) has a trapezoidal section: a bed ``bed_width`` wide, banks
``bank_height`` high rising 1 in ``side_slope``. Water enters through an inflow buffer at x = 0
at depth ``depth`` and Froude number ``froude``, and leaves past the end of the bed. A deck slab,
written by this file as a USD mesh (``deck.usda`` in the system's temporary folder) and loaded
back through usd-core, spans the channel at ``deck_x`` with its underside ``deck_clearance`` above
the bed; two round-nosed piers carry it. Logs (the paper's log, scaled) are released upstream.

Series: ``level_upstream`` (m), ``discharge`` (m^3/s), ``force_deck`` and ``force_piers`` (N,
world axes) with their moments and water/log parts, ``projected_area_ratio``, particle accounting.
"""

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np

import warpmps
from warpmps import geometry as G
from warpmps import meshes
from warpmps.bodies import LogParams, body_mass_properties, log_shape
from warpmps.config import check_range
from warpmps.diagnostics import Blockage, ChannelLevel, ParticleAccounting, SectionDischarge, SolidForce
from warpmps.emitters import Inflow, LogFeeder, Outflow


@dataclass(frozen=True)
class Params:
    """Lengths in m, at model scale; the channel's own frame (x along the bed, z normal to it).

    Attributes:
        d0 [m]: particle diameter, at most depth / 2.5.
        length [m]: length of the bed from the inflow to its downstream end.
        bed_width [m]: width of the channel's flat bed.
        bank_height [m]: height of the banks above the bed.
        side_slope: the banks rise 1 in side_slope (horizontal run per unit rise).
        slope: bed slope (rise over run); gravity is tilted by it.
        depth [m]: water depth at the inflow and at the start.
        froude: Froude number U / sqrt(g depth) of the inflow.
        deck_x [m]: upstream face of the deck, along the bed.
        deck_length [m]: length of the deck along the flow.
        deck_thickness [m]: thickness of the deck slab.
        deck_clearance [m]: height of the deck's underside above the bed.
        pier_width [m]: width of each round-nosed pier across the flow.
        pier_length [m]: length of each pier along the flow.
        log_count: logs the feeder releases (0: none).
        log_length [m]: length of each log (trunk only, 2 d0 thick).
        feeder_rate [1/s]: logs released per second.
        feeder_start [s]: time of the first release.
    """

    d0: float = 0.05
    length: float = 3.0
    bed_width: float = 0.6
    bank_height: float = 0.35
    side_slope: float = 1.0
    slope: float = 0.02
    depth: float = 0.15
    froude: float = 0.8
    deck_x: float = 1.8
    deck_length: float = 0.3
    deck_thickness: float = 0.1
    deck_clearance: float = 0.25
    pier_width: float = 0.1
    pier_length: float = 0.25
    log_count: int = 2
    log_length: float = 0.4
    feeder_rate: float = 2.0
    feeder_start: float = 0.3

    def __post_init__(self):
        check_range("d0", self.d0, 0.0, self.depth / 2.5, lo_open=True)
        check_range("length", self.length, 20 * self.d0, None)
        check_range("bed_width", self.bed_width, 4 * self.d0, None)
        check_range("bank_height", self.bank_height, self.depth, None, lo_open=True)
        check_range("side_slope", self.side_slope, 0.0, 10.0)
        check_range("slope", self.slope, 0.0, 0.3)
        check_range("depth", self.depth, 2 * self.d0, None)
        check_range("froude", self.froude, 0.0, 3.0, lo_open=True)
        check_range("deck_x", self.deck_x, 0.5, self.length - self.deck_length - 0.2)
        check_range("deck_clearance", self.deck_clearance, self.depth, self.bank_height, lo_open=True)
        check_range("deck_thickness", self.deck_thickness, 2 * self.d0, None)
        check_range("pier_width", self.pier_width, 2 * self.d0, self.bed_width / 3)
        check_range("pier_length", self.pier_length, self.pier_width, self.deck_length)
        check_range("log_count", self.log_count, 0, 100)
        check_range("log_length", self.log_length, 4 * self.d0, self.bed_width)
        check_range("feeder_rate", self.feeder_rate, 0.0, None, lo_open=True)
        check_range("feeder_start", self.feeder_start, 0.0, None)


def inflow_velocity(p, solver):
    g_n = -float(solver.gravity[2])
    return p.froude * math.sqrt(g_n * p.depth)


def write_deck_mesh(p, width):
    """The deck slab as a USD mesh file (what a user would export from their CAD or Blender)."""
    lo = (p.deck_x, -0.5 * p.d0, p.deck_clearance)
    hi = (p.deck_x + p.deck_length, width + 0.5 * p.d0, p.deck_clearance + p.deck_thickness)
    path = os.path.join(tempfile.gettempdir(), f"warpmps_example_deck_{os.getpid()}.usda")
    meshes.write_usd_mesh(path, meshes.box_mesh(lo, hi, name="deck"), prim_path="/Bridge/Deck")
    return path


class TrapezoidBridge(warpmps.Scene):
    name = "trapezoid_bridge"
    description = "trapezoidal channel, two round piers, a deck from a USD mesh, logs"
    Params = Params
    solver_defaults = {"gravity_ramp": 0.0}
    run_defaults = {"duration": 3.0, "output_interval": 0.02}

    def solver_defaults_for(self, p):
        return {"gravity": G.channel_gravity(p.slope)}

    def reference_speed(self, p, solver):
        return max(inflow_velocity(p, solver), math.sqrt(9.81 * p.depth))

    def build(self, b, p, solver):
        d = p.d0
        U = inflow_velocity(p, solver)
        buffer = 4 * d
        section = G.trapezoid_section(p.bed_width, p.bank_height, p.side_slope)
        width = section[-1][0]  # top width (m)
        run = section[1][0]     # bank run: the bed spans [run, run + bed_width)
        b.add_solid(G.Channel(section, p.length + buffer + 3 * d, x0=-buffer - 3 * d, overbank=3 * d), name="channel")
        deck_file = write_deck_mesh(p, width)
        try:
            b.add_solid(G.MeshSolid(deck_file, name="deck"), name="deck")
            piers = [G.pier((p.deck_x + 0.5 * p.deck_length, run + p.bed_width * f), p.pier_width, p.pier_length, -3 * d,
                            p.deck_clearance, shape="round", name=f"pier_{k}") for k, f in enumerate((1 / 3, 2 / 3))]
            b.add_solid(G.Union(*piers, name="piers"), name="piers")
            water_lo, water_hi = (0.0, 0.0, 0.0), (p.length, width, p.depth)
            b.add_fluid(G.Box(water_lo, water_hi), velocity=(U, 0.0, 0.0))
            b.add_fluid(G.Box((-buffer, 0.0, 0.0), (0.0, width, p.depth)), velocity=(U, 0.0, 0.0), kind="inflow")
            b.build_solids()
        finally:
            os.remove(deck_file)

        # logs, released by the feeder from x = 0.3 m, spread across the bed
        if p.log_count:
            lp = LogParams(d0=d, trunk_length=p.log_length, trunk_diameter=2 * d, root_length=0.0)
            shape = log_shape(lp, solver.rho0)
            rest = shape.points - body_mass_properties(shape)[1]
            times, poses = [], []
            for k in range(p.log_count):
                z = p.depth + 0.02 - float(np.min(rest[:, 2] - 0.5 * shape.diameters))
                y = run + p.bed_width * (2 * (k % 3) + 1) / 6.0
                times.append(p.feeder_start + k / p.feeder_rate)
                poses.append(np.array([0.3, y, z, 0.0, 0.0, 0.0, 1.0]))
            b.add_emitter(LogFeeder(shape, times, poses, [(U, 0.0, 0.0)] * p.log_count, surface_ref=p.depth,
                                    names=[f"log_{k}" for k in range(p.log_count)]))

        b.add_emitter(Inflow(0.0, buffer, (U, 0.0, 0.0)))
        b.add_emitter(Outflow(p.length, -0.2, x_far=p.length + 1.0, x_back=-buffer - 3 * d, y_lo=-4 * d, y_hi=width + 4 * d,
                              z_floor=-0.5))
        inflow_per_s = p.depth * p.bed_width * U / d**3
        b.capacity = int(1.5 * b.count) + int(2 * inflow_per_s) + 1024 + p.log_count * 200
        b.domain_margin = 1.5

        b.add_diagnostic(ChannelLevel("level_upstream", p.deck_x - 0.4, 0.2, run, run + p.bed_width, d),
                         SectionDischarge(0.3, 0.2, 0.0, width))
        for solid in ("deck", "piers"):
            b.add_diagnostic(*SolidForce(solid, slope_angle=math.atan(p.slope)).series())
        b.add_diagnostic(Blockage(p.deck_x, 0.5, 0.0, width, p.bank_height + 0.3, d, p.bed_width * p.depth))
        b.add_diagnostic(ParticleAccounting(solver.rho0 * d**3))
        b.attrs.update({"inflow_velocity": U, "top_width": width, "slope_angle": math.atan(p.slope)})


SCENE = TrapezoidBridge()
