"""No wall penetration (kernels/wall_penetration.py, terms/wall_penetration.py).

- The kernel against a float64 NumPy version of its docstring on a wall slab (1 wall + 2 dummy
  layers) with water particles in front of it (left alone), inside wall-layer and dummy-layer
  cells (moved out along the boundary gradient, inward velocity removed) and at a corner.
  Tolerance: 1e-6 m on positions (float32 positions of ~0.1 m carry ~1e-8 m; the normal is a
  float32 neighbour sum, RTOL ~1e-5 of its unit length), 1e-5 m/s on velocities of ~1 m/s.
- A water block thrown at 4 m/s against a tank wall (d0 = 2.5 cm, 512 water particles, 0.15 s):
  no water particle inside a wall or dummy cell at any sample, and none escapes. Measured without
  the correction (wall_penetration = "off", same case): 19 particles behind the wall at the worst
  sample and 6 escaped through it (2026-12-16, CPU).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import warp as wp

import warpmps
from warpmps.builder import SceneBuilder
from warpmps import terms
from warpmps.config import SolverConfig
from warpmps.kernels.neighbors import NeighborList, listed_static
from warpmps.scene import Scene
from warpmps.state import COUNTERS
from warpmps.state import N_COUNTERS
from warpmps.terms.wall_penetration import launch_commit_corrections, launch_wall_penetration

from support import make_grid

D0 = 0.01


def reference(x_b, d_b, x, v, radius):
    """The docstring's correction in float64: x, v of water particles [M, 3]; boundary x_b, d_b."""
    x_out, v_out, moved = x.copy(), v.copy(), np.zeros(len(x), bool)
    for i in range(len(x)):
        rel = x[i] - x_b  # x_i - x_j
        r = np.linalg.norm(rel, axis=1)
        near = (r < radius) & (r > 0)
        w = np.where(near, radius / np.where(near, r, 1.0) - 1.0, 0.0)
        g = (w[:, None] * rel / np.where(r > 0, r, 1.0)[:, None]).sum(axis=0)
        inside = np.nonzero(near & np.all(np.abs(rel) < 0.5 * d_b[:, None], axis=1))[0]
        if len(inside) == 0 or np.linalg.norm(g) == 0.0:
            continue
        n = g / np.linalg.norm(g)
        j = inside[-1]
        h = 0.5 * d_b[j]
        t = min(((h if n[a] > 0 else -h) - rel[j, a]) / n[a] for a in range(3) if abs(n[a]) > 1e-6)
        x_out[i] = x[i] + (t + 1e-3 * h) * n
        vn = v[i] @ n
        if vn < 0:
            v_out[i] = v[i] - vn * n
        moved[i] = True
    return x_out, v_out, moved


@wp.kernel
def static_covered(nbr: NeighborList, count: wp.array(dtype=wp.int32), x: wp.array(dtype=wp.vec3), radius: float,
                   out: wp.array(dtype=wp.int32)):
    i = wp.tid()
    if i < count[0]:
        out[i] = wp.where(listed_static(nbr, i, x[i], radius), 1, 0)


def test_wall_penetration_against_reference(device):
    """The correction against the float64 reference, with the boundary candidates from the hash
    grid and from the step's neighbour list (where it covers the wall particles near x_i)."""
    b = SceneBuilder(D0)
    idx = np.stack(np.meshgrid(np.arange(-3, 4), np.arange(-3, 4), np.arange(-3, 0), indexing="ij"), -1).reshape(-1, 3)
    x_b = (idx + 0.5) * D0  # a floor: cells z in [-3 d, 0), layer 1 (wall) at z = -d/2, dummies below
    wall = idx[:, 2] == -1
    b.add_particles(x_b[wall], "wall")
    b.add_particles(x_b[~wall], "dummy")
    water = np.array([
        [0.0005, 0.0003, 0.006],     # in front of the wall: untouched
        [0.0012, -0.0021, -0.002],   # inside a wall cell, moving down
        [0.0031, 0.0004, -0.004],    # inside a wall cell, moving up: position corrected, velocity kept
        [-0.0007, 0.0015, -0.013],   # inside a dummy cell (second layer)
        [0.0290, 0.0290, -0.001],    # at the slab's corner cell
    ])
    vel = np.array([[0.1, 0.0, -1.0], [0.3, -0.2, -1.2], [0.0, 0.5, 0.8], [-0.4, 0.0, -2.0], [1.0, 1.0, -1.0]])
    sl = b.add_particles(water, "fluid", velocity=vel)
    cfg = SolverConfig(sound_speed=10.0)
    model, state = b.finalize(cfg, 10.0, device, overlap_fraction=None)  # the water sits in the wall by design
    grid = make_grid(model, state.particle_x)
    kind = model.particle_kind.numpy()
    xs = state.particle_x.numpy().astype(np.float64)
    bnd = (kind == 1) | (kind == 2)
    want_x, want_v, moved = reference(xs[bnd], model.particle_diameter.numpy()[bnd].astype(np.float64), xs[sl],
                                      state.particle_v.numpy()[sl].astype(np.float64), 1.5 * D0)
    assert moved.tolist() == [False, True, True, True, True]
    # the hash grid alone; the step's neighbour list built on these positions (every water particle
    # takes it: kernels/neighbors.py listed_static); and that list with particle 1's build position
    # moved 0.8 d away, past what the list's radius (2.2 d here, so 0.7 d beyond r_w) covers for it (it takes the grid)
    radius = model.params.query_radius + 0.1 * D0
    for path in ("grid", "list", "list, one past its reach"):
        nbr = None
        if path != "grid":
            nbr = terms.neighbor_list(model.capacity, 64, radius, 0.05 * D0, device)
            terms.launch_build_neighbor_list(model, grid, state.particle_count, state.particle_x, nbr)
            if path != "list":
                xr = nbr.x_ref.numpy().copy()
                xr[sl.start + 1, 0] += 0.8 * D0
                nbr.x_ref.assign(xr)
            covered = wp.zeros(model.capacity, dtype=wp.int32, device=device)
            wp.launch(static_covered, model.capacity, inputs=[nbr, state.particle_count, state.particle_x, 1.5 * D0], outputs=[covered], device=device)
            assert covered.numpy()[sl].tolist() == ([1] * 5 if path == "list" else [1, 0, 1, 1, 1])
        x_new = wp.clone(state.particle_x)
        v_new = wp.clone(state.particle_v)
        corrections = wp.zeros(1, dtype=wp.int32, device=device)
        launch_wall_penetration(model, grid, state.particle_count, state.particle_x, x_new, v_new, corrections, nbr)
        got_x, got_v = x_new.numpy()[sl], v_new.numpy()[sl]
        assert int(corrections.numpy()[0]) == 4, path
        np.testing.assert_allclose(got_x, want_x, rtol=0, atol=1e-6, err_msg=path)
        np.testing.assert_allclose(got_v, want_v, rtol=0, atol=1e-5, err_msg=path)
    assert got_x[1, 2] > 0.0  # out of the wall layer into the open
    cell = np.floor(water[3] / D0)
    assert not np.array_equal(np.floor(got_x[3] / D0), cell)  # out of its dummy cell (deeper ones leave over several steps)
    assert got_v[2].tolist() == pytest.approx(vel[2].tolist(), abs=1e-7)  # moving out of the wall already
    # the walls did not move
    assert np.array_equal(x_new.numpy()[bnd], state.particle_x.numpy()[bnd])


@dataclasses.dataclass(frozen=True)
class SlamParams:
    d0: float = 0.025


class Slam(Scene):
    """A water block (0.2 m cube) thrown at 4 m/s against the wall x = 0 of a closed tank."""

    name = "wall_slam"
    Params = SlamParams
    run_defaults = {"duration": 0.15, "output_interval": 0.01}

    def reference_speed(self, p, solver):
        return 4.0

    def build(self, b, p, solver):
        b.add_fluid_block((0.2, 0, 0), (0.4, 0.2, 0.2), velocity=(-4.0, 0.0, 0.0))
        b.add_tank((0, 0, 0), (0.6, 0.2, 0.4), open_top=False)


def behind_walls(sim, x_b, h_b):
    """Water particles whose centre lies inside a wall or dummy cell (brute force)."""
    x = sim.positions("fluid").astype(np.float64)
    count = 0
    for k in range(0, len(x), 256):
        dist = np.abs(x[k:k + 256, None, :] - x_b[None, :, :]).max(axis=2)
        count += int(np.any(dist < h_b[None, :], axis=1).sum())
    return count


def test_water_thrown_at_a_wall_stays_in_the_tank(device):
    sim = warpmps.Simulation(Slam(), device=device)
    assert "wall_penetration" in sim.stages
    kind = sim.model.particle_kind.numpy()
    bnd = (kind == 1) | (kind == 2)
    x_b = sim.state.particle_x.numpy()[bnd].astype(np.float64)
    h_b = 0.5 * sim.model.particle_diameter.numpy()[bnd].astype(np.float64)
    water = len(sim.positions("fluid"))
    counts = []
    sim.run(on_output=lambda s: counts.append(behind_walls(s, x_b, h_b)))
    assert len(counts) == 15 and max(counts) == 0, counts
    assert len(sim.positions("fluid")) == water and sim.series["particles_escaped"][-1] == 0
    assert sim.state.counters.numpy()[COUNTERS["wall_corrections"]] > 0  # the impact did push particles into the wall


def test_tripped_step_counts_no_correction(device):
    """The step's corrections reach the counters only when the step commits: commit_corrections adds
    each member's tally to its own counter unless the guard tripped, and zeroes the tally either
    way (a batch redoes a tripped step for its survivors, which must not count it twice). Two
    members' counters, exact integers."""
    from warpmps.kernels.common import NO_TRIP

    from types import SimpleNamespace

    two = SimpleNamespace(member_count=2, device=wp.get_device(device))  # what launch_commit_corrections reads of a model

    k = COUNTERS["wall_corrections"]
    counters = wp.array(np.arange(2 * N_COUNTERS, dtype=np.int32), dtype=wp.int32, device=device)
    before = counters.numpy().copy()
    tally = wp.array(np.array([5, 7], np.int32), dtype=wp.int32, device=device)
    tripped = wp.array(np.array([3 * 2**28 + 11], np.int32), dtype=wp.int32, device=device)
    launch_commit_corrections(two, tripped, counters, tally)
    assert np.array_equal(counters.numpy(), before) and tally.numpy().tolist() == [0, 0]
    tally.assign(np.array([5, 7], np.int32))
    launch_commit_corrections(two, wp.array(np.array([NO_TRIP], np.int32), dtype=wp.int32, device=device), counters, tally)
    want = before.copy()
    want[k] += 5
    want[N_COUNTERS + k] += 7
    assert np.array_equal(counters.numpy(), want) and tally.numpy().tolist() == [0, 0]


def test_wall_penetration_switch():
    assert "wall_penetration" not in warpmps.Simulation(Slam(), device="cpu", wall_penetration="off").stages
    with pytest.raises(warpmps.ConfigError, match="wall_penetration"):
        warpmps.make_case("dam_break", wall_penetration="yes")
