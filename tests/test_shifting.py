"""The particle-shifting term (warpmps/terms/shifting.py, kernels/shifting.py), the demonstration of
a term added in one module: against a brute-force float64 NumPy version of its docstring's
equation on a mixed cloud, on a lattice (zero shift by symmetry, a displaced particle pulled back),
and its switch: off by default (no stage), on through SolverConfig.term_options, bad options refused.

Tolerance of the cloud check: RTOL_SUM of the per-particle scale, sum_j |r_ij| w / r^2 times the
factor C d^2 D0 / n0 (a float32 neighbour sum, see tests/support/clouds.py)."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

import warpmps
from warpmps.config import ConfigError, SolverConfig
from warpmps.terms.shifting import launch_shifting

from support import f32
from support import reference as ref
from support.clouds import C, RTOL_SUM, make_cloud, setup

COEFF = 0.02


def shift_reference(cloud, n_star, n0, re_ratio, beta, coefficient):
    """dx_i = -C d_i^2 D0 / n0 sum_j (r_ij / r^2) w(r, r_ei) over non-dummy j that i sees, for water
    with n*_i >= beta n0 (float64); and the per-particle magnitude scale of that sum."""
    rij, r = ref.pairs(cloud.x)
    kind = np.asarray(cloud.kind)
    see = ref.sees(kind, cloud.body) & (kind[None, :] != "dummy")
    np.fill_diagonal(see, False)
    rei = re_ratio * np.asarray(cloud.d, np.float64)
    w = np.where(see, ref.weight(r, rei[:, None]), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(w > 0, w / np.where(r > 0, r * r, 1.0), 0.0)
    g = (f[:, :, None] * rij).sum(axis=1)
    factor = coefficient * np.asarray(cloud.d, np.float64) ** 2 * 3.0 / n0
    moves = (kind == "fluid") & (n_star >= beta * n0)
    dx = np.where(moves[:, None], -factor[:, None] * g, 0.0)
    scale = factor * (f * r).sum(axis=1)
    return dx, scale, moves


def test_shifting_against_brute_force(device):
    cloud = make_cloud(31)
    cfg = SolverConfig(sound_speed=C)
    s = setup(cloud, device, cfg)
    rng = np.random.default_rng(5)
    n0 = s.model.n0
    n_star = np.zeros(s.cap, np.float32)
    n_star[: s.n] = f32(n0 * rng.uniform(0.9, 1.05, s.n))  # about half the water counts as interior (beta = 0.97)
    x_new0 = f32(np.asarray(cloud.x) + rng.uniform(-0.01, 0.01, (s.n, 3)))
    x_new = np.zeros((s.cap, 3), np.float32)
    x_new[: s.n] = x_new0
    out = wp.array(x_new, dtype=wp.vec3, device=device)
    launch_shifting(s.model, s.grid, s.state.particle_count, COEFF, s.x, wp.array(n_star, dtype=float, device=device), out)
    got = out.numpy()
    dx, scale, moves = shift_reference(cloud, n_star[: s.n].astype(np.float64), n0, cfg.re_ratio, cfg.beta, COEFF)
    assert moves.sum() >= 10 and (~moves).sum() >= 10  # both branches are exercised
    err = np.abs(got[: s.n] - x_new0 - dx).max(axis=1)
    # |x| ~ 1 m in float32 adds ~1e-7 m of rounding to the moved position itself
    assert np.all(err <= RTOL_SUM * scale + 2e-7), f"worst {np.max(err - RTOL_SUM * scale):.3g} m"
    assert np.array_equal(got[: s.n][~moves], x_new0[~moves])  # the others are left exactly as they were
    assert np.array_equal(got[s.n:], x_new[s.n:])  # inactive slots untouched


def lattice_sim(device, coefficient, displaced=0.0):
    """A 9^3 block of water on the d0 lattice in a walled box, no gravity; the centre particle moved
    by ``displaced`` d0 along x."""
    from warpmps.builder import SceneBuilder

    d0 = 0.01
    b = SceneBuilder(d0)
    idx = np.stack(np.meshgrid(*[np.arange(9)] * 3, indexing="ij"), -1).reshape(-1, 3).astype(np.float64)
    x = idx * d0
    centre = int(np.flatnonzero((idx == 4).all(axis=1))[0])
    x[centre, 0] += displaced * d0
    b.add_particles(x, "fluid")
    cfg = SolverConfig(sound_speed=10.0, gravity=(0.0, 0.0, 0.0), nu=0.0, collision="off", neighbor_list_size=0,  # the grid: no list is built here
                       term_options={"shifting": {"coefficient": coefficient}} if coefficient else {})
    model, state = b.finalize(cfg, 10.0, device, require_bodies=False)
    return model, state, x, centre


@pytest.mark.parametrize("displaced", [0.0, 0.1], ids=["lattice", "displaced"])
def test_shifting_on_a_lattice(device, displaced):
    """Perfect lattice: the gradient sum of an interior particle is zero by symmetry (float32 round-off
    of ~100 terms of size up to 1/d0: |dx| < 1e-6 d0); the centre particle moved by 0.1 d0 along +x is
    pulled back along -x (the term evens out the spacing) by the brute-force amount (rel. 1e-4)."""
    from warpmps.solver import Solver

    model, state, x, centre = lattice_sim(device, COEFF, displaced)
    solver = Solver(model, state)
    assert "shifting" in solver.stages and solver.stages.index("shifting") == solver.stages.index("corrector") + 1
    solver.buffers.particle_x_star.assign(state.particle_x)
    solver.build_grid(solver.buffers.particle_x_star)
    solver.buffers.particle_n_new.fill_(float(model.n0))  # every particle interior
    solver.buffers.particle_x_new.assign(state.particle_x)
    dict(zip(solver.stages, solver.stage_list))["shifting"].run()
    x0 = state.particle_x.numpy()[: len(x)]
    dx = solver.buffers.particle_x_new.numpy()[: len(x)] - x0
    centre = int(np.argmin(np.linalg.norm(x0 - x[centre], axis=1)))  # its slot (the builder may order particles)
    x = x0.astype(np.float64)
    d0 = 0.01
    if displaced == 0.0:
        assert np.abs(dx[centre]).max() < 1e-6 * d0
    else:
        assert dx[centre, 0] < 0.0 and np.abs(dx[centre, 1:]).max() < 1e-6 * d0
        r = x - x[centre]
        dist = np.linalg.norm(r, axis=1)
        re = model.solver_config.re_ratio * d0
        w = ref.weight(dist, re)
        sel = (dist > 0) & (w > 0)
        g = ((w[sel] / dist[sel] ** 2)[:, None] * r[sel]).sum(axis=0)
        want = -COEFF * d0**2 * 3.0 / model.n0 * g
        assert dx[centre, 0] == pytest.approx(want[0], rel=1e-4)


def test_shifting_is_off_by_default_and_checks_its_options():
    sim = warpmps.Simulation("dam_break_small", device="cpu")
    assert "shifting" not in sim.stages
    with pytest.raises(ConfigError, match=r"coefficient.*\[0, 0.5\]"):
        warpmps.Simulation("dam_break_small", device="cpu", term_options={"shifting": {"coefficient": 2.0}})
    with pytest.raises(ConfigError, match="allowed the optional terms 'shifting'"):
        warpmps.Simulation("dam_break_small", device="cpu", term_options={"shiftin": {}})
    with pytest.raises(ConfigError, match="term_options"):
        SolverConfig(term_options={"shifting": 0.1})
