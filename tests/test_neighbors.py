"""Neighbour search: the hash-grid query (terms.launch_collect_neighbors, also with two clusters that alias
into the same hash cells) and the step's neighbour list (build, the half-skin check, serving positions
moved within the skin), against brute-force neighbour sets of tests/support/reference.py. Neighbour
sets are compared exactly, on clouds with no pair within BAND of a radius; list and grid passes over
the same pairs agree exactly for a minimum and to float32 round-off of a few dozen terms for sums
(rtol 1e-5 / 1e-4).

Clouds, tolerances (RTOL_SUM, RTOL_POINT) and the cut-off BAND: the docstring of tests/support/clouds.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from warpmps import terms
from warpmps.config import SolverConfig
from warpmps.kernels.neighbors import NeighborList, listed
from warpmps.terms.grid import launch_displacement_max

from support import reference as ref
from support import f32, sentinel_vec3
from support.clouds import C, CENTRE, D0, FACTORS, LIST_SKIN, filled_list, make_cloud, padded, random_pressure, sentinel_scalar, setup


@pytest.mark.parametrize("grid_dim", [128, 8])
def test_collect_neighbors(device, grid_dim):
    cfg = SolverConfig(sound_speed=C, grid_dim=grid_dim)
    cell = cfg.re_ratio * FACTORS.max() * D0  # = max(query_radius, lap_query_radius) for this cloud
    centres = [CENTRE]
    if grid_dim == 8:
        # a second cluster exactly one hash period away: it falls in the same hash cells
        centres.append(CENTRE + np.array([grid_dim * cell, 0.0, -grid_dim * cell]))
    radii = [cell, 0.12, 0.061]
    cloud = make_cloud(11, shape=(6, 5, 6), centres=centres, thresholds=lambda c: radii)
    # the largest diameter is drawn (so the cell size is the one assumed above)
    assert cloud.d.max() == f32(1.3 * D0)
    s = setup(cloud, device, cfg, spare=40)
    assert s.model.params.query_radius == pytest.approx(cell, rel=1e-6)
    count = s.state.particle_count
    for radius in radii:
        nc = wp.full(s.cap, -7, dtype=wp.int32, device=device)
        ni = wp.full((s.cap, s.cap), -1, dtype=wp.int32, device=device)
        terms.launch_collect_neighbors(s.model, s.grid, count, s.x, radius, s.cap, nc, ni)
        nc_h, ni_h = nc.numpy(), ni.numpy()
        want = ref.neighbour_sets(cloud.x, radius)
        assert np.all(nc_h[s.n:] == -7), "inactive slots got a neighbour count"
        assert np.all(ni_h[s.n:] == -1), "inactive slots got neighbours"
        for i in range(s.n):
            k = int(nc_h[i])
            got = ni_h[i, :k].tolist()
            assert len(got) == len(set(got)), f"radius {radius}: particle {i} lists a neighbour twice"
            assert set(got) == want[i], (f"radius {radius}: particle {i} at {cloud.x[i]}: missing {sorted(want[i] - set(got))}, "
                                         f"extra {sorted(set(got) - want[i])}")
            assert np.all(ni_h[i, k:] == -1)
        assert sum(len(w) for w in want) > 4 * s.n  # the sets are not trivially empty
    if grid_dim == 8:
        # precondition of the aliasing case: the two clusters fall into the same (periodic) hash cells,
        # yet are 2.2 m apart, so no neighbour set mixes them
        half = s.n // 2
        keys = [set(map(tuple, np.floor(cloud.x[sl] / cell).astype(int) % grid_dim)) for sl in (slice(0, half), slice(half, None))]
        assert len(keys[0] & keys[1]) >= len(keys[0]) // 2
        assert all(j < half for i, w in enumerate(ref.neighbour_sets(cloud.x, cell)[:half]) for j in w)


@pytest.mark.parametrize("list_size", [64, 6], ids=["list", "list_overflow"])
def test_neighbor_list_matches_brute_force(device, list_size):
    """The step's list is, for every non-dummy particle, exactly the set of j != i it sees within
    the list radius (brute force); a particle with more neighbours than the list holds keeps its
    true count (and its first slots). The build marks the list valid."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(43, thresholds=lambda c: [np.full((1, 1), cfg.re_ratio * c.d.max() + LIST_SKIN)])
    s = setup(cloud, device, cfg)
    radius = cfg.re_ratio * cloud.d.max() + LIST_SKIN
    r = np.linalg.norm(cloud.x[:, None, :] - cloud.x[None, :, :], axis=-1)
    s.grid.build(s.x, radius)
    nbr = filled_list(s, device, list_size, radius)
    want = ref.sees(cloud.kind, cloud.body) & (r < radius) & ~np.eye(cloud.n, dtype=bool)
    count, index = nbr.count.numpy(), nbr.index.numpy()
    live = np.nonzero(cloud.kind != "dummy")[0]
    assert int(nbr.ok.numpy()[0]) == 1 and np.any(count[live] > 6)
    for i in live:
        assert count[i] == np.count_nonzero(want[i]), f"particle {i}"
        got = set(index[: min(count[i], list_size), i].tolist())
        assert got <= set(np.nonzero(want[i])[0].tolist()) and len(got) == min(count[i], list_size)


def test_neighbor_list_check(device):
    """The list is given up as soon as one particle moves more than half the skin (or is non-finite)."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(44)
    s = setup(cloud, device, cfg)
    for shift, ok in ((0.49 * LIST_SKIN, 1), (0.51 * LIST_SKIN, 0), (math.nan, 0)):
        nbr = filled_list(s, device, 64)
        x = s.x.numpy().copy()  # (on the CPU numpy() is a view)
        x[5, 1] += shift
        moved = wp.array(x, dtype=wp.vec3, device=device)
        terms.launch_check_neighbor_list(s.model, s.state.particle_count, moved, nbr)
        assert int(nbr.ok.numpy()[0]) == ok, f"shift {shift}"


@wp.kernel
def listed_at(nbr: NeighborList, count: wp.array(dtype=wp.int32), x: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.int32)):
    """out[i] = 1 where a pair pass at x takes particle i's neighbours from the list."""
    i = wp.tid()
    if i < count[0]:
        out[i] = wp.where(listed(nbr, i, x[i]), 1, 0)


@pytest.mark.parametrize("moved", [0.45, 3.0, "one_fast", "non_finite"],
                         ids=["within_half_skin", "past_the_skin", "one_fast_particle", "non_finite_particles"])
def test_neighbor_list_on_moved_positions(device, moved):
    """The skin: a list built on x serves positions moved by up to half the skin with the same
    pairs as the grid on the moved positions (number density, p_hat, pressure gradient); moved
    further, the check gives the list up and the passes take the grid, with the same result.
    One fast particle (moved 0.8 skin, the rest 0.1 skin, a few 0.3 skin) sends only itself and
    the particles with |d_i| + D > skin to the grid (the per-particle test of kernels/neighbors.py),
    again with the grid's result. Non-finite positions (a NaN and an inf, as a blow-up makes before
    the guard sees it) send only themselves to the grid and widen nothing: D and the grid slack are
    the largest finite move, and every other particle keeps its list and its result."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(47)
    s = setup(cloud, device, cfg)
    nbr = filled_list(s, device, 1024)  # built on the cloud's positions
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(s.n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    x = s.x.numpy().copy()
    if moved == "one_fast":
        dist = np.full(s.n, 0.1 * LIST_SKIN)
        dist[[3, 11, 17]] = 0.3 * LIST_SKIN  # 0.3 + 0.8 > 1: these take the grid too
        dist[5] = 0.8 * LIST_SKIN
    elif moved == "non_finite":
        dist = np.full(s.n, 0.1 * LIST_SKIN)
        dist[[3, 11, 17]] = 0.3 * LIST_SKIN
    else:
        dist = np.full(s.n, moved * 0.5 * LIST_SKIN)
    x[: s.n] += (dist[:, None] * dirs).astype(np.float32)
    bad = [5, 20] if moved == "non_finite" else []
    if bad:
        x[5] = (np.nan, 0.0, 0.0)
        x[20] = (0.0, np.inf, 0.0)
        dist[bad] = np.inf
    xm = wp.array(x, dtype=wp.vec3, device=device)
    terms.launch_check_neighbor_list(s.model, s.state.particle_count, xm, nbr)
    assert int(nbr.ok.numpy()[0]) == (1 if moved not in ("one_fast", "non_finite") and moved < 1 else 0)
    on_list = wp.zeros(s.cap, dtype=wp.int32, device=device)
    wp.launch(listed_at, s.cap, inputs=[nbr, s.state.particle_count, xm], outputs=[on_list], device=device)
    fits = nbr.count.numpy()[: s.n] <= 1024
    if moved == "one_fast":
        assert float(nbr.dmax.numpy()[0]) == pytest.approx(0.8 * LIST_SKIN, rel=1e-5)  # D, the largest displacement
        want = fits & (dist + 0.8 * LIST_SKIN <= LIST_SKIN * (1 + 1e-6))
        assert want.sum() > s.n // 2 and not want[5] and not want[[3, 11, 17]].any()
        assert np.array_equal(on_list.numpy()[: s.n] == 1, want), "the per-particle test must keep the slow particles on the list"
    elif moved == "non_finite":
        assert int(nbr.stale.numpy()[0]) == 1  # the next build runs
        assert float(nbr.dmax.numpy()[0]) == pytest.approx(0.3 * LIST_SKIN, rel=1e-5)  # the largest finite move
        want = fits & np.isfinite(dist)
        assert want.sum() > s.n // 2 and not want[bad].any()
        assert np.array_equal(on_list.numpy()[: s.n] == 1, want), "a non-finite particle must not send the others to the grid"
    else:
        assert np.array_equal(on_list.numpy()[: s.n] == 1, fits & (moved < 1))
    grid = wp.HashGrid(16, 16, 16, device=device)
    grid.build(xm, cfg.re_ratio * float(cloud.d.max()))
    p = wp.array(padded(random_pressure(cloud, rng), s.cap, 1e7), dtype=float, device=device)
    v = wp.zeros(s.cap, dtype=wp.vec3, device=device)
    # the step's grid is built on the positions before the move (x(t)): the grid passes widen their
    # queries by the largest move, D = max |xm - x| (terms/grid.py), and find the same pairs
    old_grid = wp.HashGrid(16, 16, 16, device=device)
    old_grid.build(s.x, cfg.re_ratio * float(cloud.d.max()))
    slack = wp.zeros(1, dtype=float, device=device)
    launch_displacement_max(s.model, s.state.particle_count, s.x, xm, slack)
    assert float(slack.numpy()[0]) == pytest.approx(float(np.max(dist[np.isfinite(dist)])), rel=1e-4)
    outs = []
    for lst, g, sl in ((nbr, grid, None), (None, grid, None), (None, old_grid, slack)):
        n_out, pm_out, a_out = sentinel_scalar(s.cap, device), sentinel_scalar(s.cap, device), sentinel_vec3(s.cap, device)
        terms.launch_number_density(s.model, g, s.state.particle_count, xm, n_out, lst, sl)
        terms.launch_pressure_min(s.model, g, s.state.particle_count, xm, p, pm_out, lst, sl)
        terms.launch_pressure_gradient(s.model, g, s.state.particle_count, 1, 0.0, xm, v, p, pm_out, a_out, lst, sl)
        outs.append([o.numpy()[: s.n] for o in (n_out, pm_out, a_out)])
    (n1, pm1, a1), (n2, pm2, a2), (n3, pm3, a3) = outs
    assert np.array_equal(pm3, pm2)
    np.testing.assert_allclose(n3, n2, rtol=1e-5, atol=1e-6 * np.abs(n2).max())
    np.testing.assert_allclose(a3, a2, rtol=1e-4, atol=1e-5 * np.abs(a2).max())
    assert np.any(n2 > 0)
    assert np.array_equal(pm1, pm2)  # a minimum over the same pairs is exact
    # sums over the same pairs in another order: float32 round-off of a few dozen terms
    np.testing.assert_allclose(n1, n2, rtol=1e-5, atol=1e-6 * np.abs(n2).max())
    np.testing.assert_allclose(a1, a2, rtol=1e-4, atol=1e-5 * np.abs(a2).max())


def test_a_finite_position_too_far_to_square_widens_every_query(device):
    """A finite position so far away that |x - x_ref|^2 overflows float32 (1e20 m) may still pair
    with another such particle, so it is not left out like a non-finite one: D and the grid slack
    become 1e30 (every query then visits every grid cell, and the guard ends that step)."""
    cloud = make_cloud(49)
    s = setup(cloud, device, SolverConfig(sound_speed=C))
    nbr = filled_list(s, device, 1024)
    x = s.x.numpy().copy()
    x[7] = (1.0e20, 0.0, 0.0)
    xm = wp.array(x, dtype=wp.vec3, device=device)
    terms.launch_check_neighbor_list(s.model, s.state.particle_count, xm, nbr)
    assert int(nbr.ok.numpy()[0]) == 0 and int(nbr.stale.numpy()[0]) == 1
    assert float(nbr.dmax.numpy()[0]) == pytest.approx(1.0e30, rel=1e-6)
    slack = wp.zeros(1, dtype=float, device=device)
    launch_displacement_max(s.model, s.state.particle_count, s.x, xm, slack)
    assert float(slack.numpy()[0]) == pytest.approx(1.0e30, rel=1e-6)
