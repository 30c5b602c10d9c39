"""Solver behaviour: stage lists, device-side dt, guard, reordering, CPU/CUDA agreement, graphs."""

import json
import math

import h5py
import pathlib

import numpy as np
import pytest
import warp as wp

import warpmps

from warpmps.config import SOUND_COURANT_BOUND
from warpmps.state import COUNTERS

from support import CPU_KERNELS, NO_CPU_REASON, perturb_by_roundoff


SMALL_HYDRO = dict(d0=0.025, length=0.15, width=0.1, depth=0.15, probe_depths=(0.05, 0.1))


def test_hydrostatic_stage_list_is_minimal(device):
    sim = warpmps.Simulation("hydrostatic", device=device, **SMALL_HYDRO)
    # Exactly what still water needs: no rigid, friction, small-particle, emitter or outflow
    # stage, no p_hat pass (the default gradient does not use it); the wall-penetration
    # correction (water and walls) and the escape removal (on_escape = "remove", the default).
    assert sim.stages == ["clock", "grid", "neighbors_moved", "neighbors", "viscosity", "predictor", "collision", "grid_slack_star", "neighbors_check",
                          "number_density", "pressure", "pressure_gradient", "corrector", "wall_penetration", "guard", "escape_check", "probes",
                          "commit", "escape_remove", "wall_corrections"]
    std = warpmps.Simulation("hydrostatic", device=device, pressure_gradient="standard", nu=0.0, collision="off",
                             damping_time=0.0, neighbor_list_size=0, wall_penetration="off", on_escape="stop", **SMALL_HYDRO)
    assert std.stages == ["clock", "grid", "predictor", "grid_slack_star", "number_density", "pressure", "pressure_min",
                          "pressure_gradient", "corrector", "guard", "probes", "commit"]


def test_dam_break_has_no_probe_stage(device):
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02)
    assert "probes" not in sim.stages and "damping" not in sim.stages


def test_adaptive_dt_on_device(device):
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02)
    c = sim.model.sound_speed
    sim.step(1)
    # at rest the sound-speed limit rules: dt = courant_sound d0 / c
    assert sim.dt == pytest.approx(0.2 * 0.02 / c, rel=1e-6)
    sim.run(0.05)
    u = float(np.max(np.linalg.norm(sim.velocities("fluid"), axis=1)))
    assert u > 0.3
    assert sim.dt <= min(0.2 * 0.02 / c, 0.2 * 0.02 / u) * (1 + 1e-3) + 1e-12


def test_output_times_are_exact(device):
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02, output_interval=0.003)
    sim.run(0.012)
    assert np.allclose(sim.series_array("time"), [0.0, 0.003, 0.006, 0.009, 0.012], rtol=0, atol=1e-9)


def test_fixed_dt_bound():
    case = warpmps.make_case("dam_break", d0=0.02)
    bound = SOUND_COURANT_BOUND * 0.02 / case.solver.sound_speed
    warpmps.make_case("dam_break", d0=0.02, dt_mode="fixed", dt=bound)  # at the bound: accepted
    with pytest.raises(warpmps.ConfigError, match="stability bound"):
        warpmps.make_case("dam_break", d0=0.02, dt_mode="fixed", dt=bound * 1.01)


def test_guard_speed_limit_keeps_last_good_state(device, tmp_path):
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02, speed_limit=0.6)
    with pytest.raises(warpmps.GuardTrip) as info:
        sim.run(0.2)
    trip = info.value
    assert trip.cause == "speed above the limit"
    msg = str(trip)
    assert f"step {trip.step}" in msg and "particle" in msg and "t = " in msg
    # the kept state is the last good one: finite, below the limit, one step before the trip
    v = sim.velocities("fluid")
    assert np.all(np.isfinite(v)) and np.max(np.linalg.norm(v, axis=1)) <= 0.6
    assert sim.steps == trip.step - 1
    # the report holds the tripping particle's values from the step that tripped, although the
    # rest of the batch was launched after it
    assert np.linalg.norm(trip.velocity) > 0.6 and np.all(np.isfinite(trip.position))
    assert trip.time > sim.time
    sim.write(tmp_path / "run.h5")
    with h5py.File(tmp_path / "run.h5") as f:
        assert f.attrs["status"] == "stopped" and "speed above the limit" in f.attrs["stop_reason"]
        for name in f["series"]:
            assert np.all(np.isfinite(f["series"][name][:]))


def test_guard_non_finite(device):
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02, on_escape="stop")  # "remove": tests/test_escape.py
    sim.step(2)
    x_before = sim.positions()
    v = sim.state.particle_v.numpy()
    kind = sim.model.particle_kind.numpy()
    victim = int(np.nonzero(kind == 0)[0][7])
    v[victim] = (math.nan, 0.0, 0.0)
    sim.state.particle_v.assign(v)
    with pytest.raises(warpmps.GuardTrip) as info:
        sim.step(3)
    assert info.value.cause == "non-finite value"
    # the NaN spreads to the victim's neighbours within the step; the guard names the lowest slot,
    # which is the victim or one of its neighbours
    ids = sim.model.particle_id.numpy()
    reported = int(np.nonzero(ids == info.value.particle)[0][0])
    assert np.linalg.norm(x_before[reported] - x_before[victim]) <= sim.model.params.lap_query_radius + 1e-6
    assert np.array_equal(sim.positions(), x_before)  # the step was not committed
    assert sim.steps == 2


def test_guard_domain(device):
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02, domain_margin=0.0, on_escape="stop")
    x = sim.state.particle_x.numpy()
    v = sim.state.particle_v.numpy()
    kind = sim.model.particle_kind.numpy()
    top = int(np.argmax(np.where(kind == 0, x[:, 2], -1e9)))
    v[top] = (0.0, 0.0, 3.0)  # shoot the top particle out of the open tank
    sim.state.particle_v.assign(v)
    with pytest.raises(warpmps.GuardTrip) as info:
        sim.run(0.1)
    assert info.value.cause == "particle left the domain"


def test_reorder_preserves_particles_and_dynamics(device):
    a, b, c = (warpmps.Simulation("dam_break", device=device, d0=0.02, reorder_interval=0) for _ in range(3))
    for sim in (a, b, c):
        sim.run(0.02)
    before = dict(zip(b.ids(), map(tuple, b.positions())))
    b.solver.reorder()
    after = dict(zip(b.ids(), map(tuple, b.positions())))
    assert before == after  # a permutation: every id keeps its exact position
    assert not np.array_equal(b.ids(), np.arange(b.particle_count))
    # c: the same run with every coordinate perturbed by one float32 round-off (6e-8 relative,
    # half an ulp) at the moment b is reordered
    perturb_by_roundoff(c)
    for sim in (a, b, c):
        sim.run(0.02)
    xa, xb, xc = (sim.positions()[np.argsort(sim.ids())] for sim in (a, b, c))
    d_reorder = np.max(np.abs(xa - xb))
    d_roundoff = np.max(np.abs(xa - xc))
    # reordering changes only the summation order: its effect after ~200 steps of the flow is
    # round-off grown by the flow, the same size as what a round-off perturbation grows into
    # (measured on the CPU: 3e-8 m vs 1e-7 m). A factor 10 allows for the spread between two
    # round-off patterns; a reordering bug (a stale or unpermuted array) would be orders larger.
    assert d_reorder <= 10.0 * d_roundoff, f"reordered vs not: {d_reorder:.3g} m; round-off perturbation: {d_roundoff:.3g} m"
    assert d_roundoff < 1e-2 * 0.02  # and round-off itself stays far below a particle size


def test_simulations_stepped_in_turn_do_not_disturb_each_other(device):
    """Two simulations alive in one process, stepped in turn, each give what it gives alone.

    Warp (1.19) replays a captured hash-grid build's descriptor copy from one host variable that
    every grid shares; without the solver's guard (an eager build of its own grid before its
    graphs replay) a dam break stepped in turn with a hydrostatic tank queried the tank's grid
    on CUDA (measured on an H100, 2026-12-15: number densities of 0 inside the water, millimetre
    errors within ten steps). The runs are deterministic (bit-identical repeats on the CPU and on
    the H100): 1e-6 m is far below the millimetres of the bug and far above a last-bit difference."""
    def dam():
        return warpmps.Simulation("dam_break", device=device, d0=0.02, reorder_interval=0)

    alone = dam()
    alone.run(0.01)
    for _ in range(12):
        alone.step(1)
    a, other = dam(), warpmps.Simulation("hydrostatic", device=device, **SMALL_HYDRO)
    a.run(0.01)
    other.run(0.01)
    for _ in range(12):
        a.step(1)
        other.step(1)
    xa = a.positions()[np.argsort(a.ids())]
    x_alone = alone.positions()[np.argsort(alone.ids())]
    assert a.steps == alone.steps
    assert np.max(np.abs(xa - x_alone)) <= 1e-6


def test_smaller_grid_cells_give_the_same_dynamics(device):
    """grid_cell_fraction = 0.5 (5 x 5 x 5 cells per query) finds the same neighbours in another
    order: the same run up to round-off (same reasoning and bound as the reordering test, against
    a run whose start positions carry one float32 round-off)."""
    runs = [warpmps.Simulation("dam_break", device=device, d0=0.02, reorder_interval=0, grid_cell_fraction=f) for f in (1.0, 0.5, 1.0)]
    c = runs[2]
    perturb_by_roundoff(c)
    for sim in runs:
        sim.run(0.02)
    a, b, c = runs
    assert b.solver.cell_size == pytest.approx(0.5 * a.solver.cell_size)
    assert a.steps == b.steps
    xa, xb, xc = (sim.positions()[np.argsort(sim.ids())] for sim in runs)
    d_cells, d_roundoff = np.max(np.abs(xa - xb)), np.max(np.abs(xa - xc))
    assert d_cells <= 10.0 * d_roundoff, f"half cells vs whole: {d_cells:.3g} m; round-off perturbation: {d_roundoff:.3g} m"
    assert d_roundoff < 1e-2 * 0.02


@pytest.mark.filterwarnings("ignore:neighbor_list_size")  # the 8-slot list is short on purpose
def test_neighbor_list_changes_speed_not_results(device):
    """The step's neighbour list (full, overflowing into the grid fallback, or off) sums the same
    pairs as the grid queries, in another order: the same run up to round-off (reasoning and
    bound as in the reordering test, against a run whose start positions carry one round-off)."""
    sizes = (64, 8, 0, 0, 64)
    runs = [warpmps.Simulation("dam_break", device=device, d0=0.02, reorder_interval=0, neighbor_list_size=k) for k in sizes[:4]]
    runs.append(warpmps.Simulation("dam_break", device=device, d0=0.02, reorder_interval=0, neighbor_rebuild="every_step"))
    c = runs[3]
    perturb_by_roundoff(c)
    for sim in runs:
        sim.run(0.02)
    assert {"neighbors", "neighbors_check"} <= set(runs[0].solver.stages) and runs[0].solver.neighbors.use == 1
    assert runs[2].solver.neighbors.use == 0 and "neighbors" not in runs[2].solver.stages
    assert int(runs[0].solver.neighbors.ok.numpy()[0]) == 1  # the last step used the list on x* too
    assert len({sim.steps for sim in runs}) == 1
    xs = [sim.positions()[np.argsort(sim.ids())] for sim in runs]
    d_roundoff = np.max(np.abs(xs[2] - xs[3]))
    for k, xk in zip(("64, lazy", "8, lazy", None, None, "64, every step"), xs):
        if k is None:
            continue
        d = np.max(np.abs(xk - xs[2]))
        assert d <= 10.0 * d_roundoff, f"list of {k} vs none: {d:.3g} m; round-off perturbation: {d_roundoff:.3g} m"
    # the lazy list was rebuilt only when a particle had moved half the skin; the other every step
    lazy, every = runs[0].solver, runs[4].solver
    assert every.neighbor_builds == runs[4].steps and 0 < lazy.neighbor_builds < runs[0].steps
    assert d_roundoff < 1e-2 * 0.02


def test_lazy_rebuilds_with_emitters_change_speed_not_results(device):
    """bridge_small (inflow, outflow, the log feeder from t = 0) with lazy neighbour-list rebuilds,
    which the emitters keep valid by marking the list stale when they convert or append particles,
    and with the per-particle validity test on x*: the same run as rebuilding every step, up to
    what a round-off perturbation of the start grows into over the same steps (bound as in the
    reordering test). The lazy list is rebuilt on fewer steps, and a log has been released."""
    kw = dict(device=device, feeder_start=0.0, log_count=2, reorder_interval=0)
    runs = [warpmps.Simulation("bridge_small", **kw), warpmps.Simulation("bridge_small", neighbor_rebuild="every_step", **kw),
            warpmps.Simulation("bridge_small", neighbor_rebuild="every_step", **kw)]
    perturb_by_roundoff(runs[2])
    assert runs[0].solver.lazy_neighbors and "neighbors_moved" in runs[0].stages
    assert not runs[1].solver.lazy_neighbors and "neighbors_moved" not in runs[1].stages
    for sim in runs:
        sim.run(0.04)
    assert len({sim.steps for sim in runs}) == 1 and len({sim.particle_count for sim in runs}) == 1
    assert int(runs[0].state.counters.numpy()[COUNTERS["logs_released"]]) >= 1
    assert int(runs[0].state.counters.numpy()[COUNTERS["inflow_to_fluid"]]) > 0
    ids = [np.sort(sim.ids()) for sim in runs]
    assert all(np.array_equal(ids[0], i) for i in ids[1:])
    xa, xb, xc = (sim.positions()[np.argsort(sim.ids())] for sim in runs)
    d_lazy, d_roundoff = np.max(np.abs(xa - xb)), np.max(np.abs(xb - xc))
    assert d_lazy <= 10.0 * d_roundoff, f"lazy vs every step: {d_lazy:.3g} m; round-off perturbation: {d_roundoff:.3g} m"
    assert d_roundoff < 1e-2 * runs[0].model.d0
    assert runs[1].solver.neighbor_builds == runs[1].steps and 0 < runs[0].solver.neighbor_builds < runs[0].steps


def test_neighbor_list_falls_back_when_particles_move_past_the_skin(device):
    """In the solver, a step whose particles move further than half the skin from x(t) marks the
    list invalid on x* (the passes then take the grid: tests/test_neighbors.py checks the results)."""
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02, neighbor_skin=1e-6)
    sim.step(3)
    assert int(sim.solver.neighbors.ok.numpy()[0]) == 0  # the falling column moved more than 5e-7 d0
    assert sim.solver.neighbor_fallbacks == 2  # steps 1 and 2, counted at the builds of steps 2 and 3
    sim = warpmps.Simulation("dam_break", device=device, d0=0.02)
    sim.step(3)
    assert int(sim.solver.neighbors.ok.numpy()[0]) == 1  # with the default skin (0.05 d0 per step) it holds
    assert sim.solver.neighbor_fallbacks == 0


@pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device")
@pytest.mark.skipif(not CPU_KERNELS, reason=NO_CPU_REASON)
def test_cpu_and_cuda_agree_and_graph_is_captured():
    runs = {}
    for dev in ("cpu", "cuda:0"):
        sim = warpmps.Simulation("dam_break", device=dev, d0=0.02, reorder_interval=0)
        sim.run(0.01)
        if dev.startswith("cuda"):
            assert sim.solver.uses_graphs and sim.solver._graphs, "the step must be replayed from a CUDA graph"
        runs[dev] = (sim.steps, sim.positions()[np.argsort(sim.ids())], sim.series_array("front_position"))
    (s_cpu, x_cpu, f_cpu), (s_gpu, x_gpu, f_gpu) = runs["cpu"], runs["cuda:0"]
    assert abs(s_cpu - s_gpu) <= 1
    # float tolerance: same kernels, different compilers (FMA contraction) and atomic order for the
    # speed maximum; after ~100 steps positions agree to a small fraction of d0
    assert np.max(np.abs(x_cpu - x_gpu)) < 1e-3 * 0.02
    assert np.allclose(f_cpu, f_gpu, atol=1e-3 * 0.02)


_RECORDED = pathlib.Path(__file__).resolve().parent / "data" / "agreement_cuda.npz"


@pytest.mark.skipif(not _RECORDED.exists(), reason="no recorded CUDA run (benchmarks/agreement.py on a GPU machine)")
@pytest.mark.skipif(not CPU_KERNELS, reason=NO_CPU_REASON)
@pytest.mark.parametrize("name", ["dam_break", "log_drop", "bridge_small"])
def test_cpu_matches_recorded_cuda_run(name):
    """A CPU run against the same run recorded on CUDA (tests/support/agreement_cases.py), where the GPU
    machine's Warp has no CPU device. Float tolerance: same kernels, different compilers (FMA
    contraction) and atomic summation order; over ~100 steps positions agree to a small fraction
    of d0 (1e-3 d0), and the recorded run must have been replayed from CUDA graphs."""
    from support import agreement_cases

    rec = np.load(_RECORDED)
    key = f"{name}/settings"
    settings = json.loads(str(rec[key])) if key in rec else agreement_cases.UNRECORDED_SETTINGS
    if f"{name}/scene" in rec and str(rec[f"{name}/scene"]) != agreement_cases.scene_fingerprint(name, settings):
        pytest.skip(f"{name}: the CUDA recording ({rec['meta/date']}) started from another build of the scene (its initial state's "
                    "fingerprint differs): re-record it with benchmarks/agreement.py on a GPU machine")
    cpu = agreement_cases.run(name, "cpu", settings)
    assert bool(rec[f"{name}/graphs"]), "the CUDA run was not replayed from a CUDA graph"
    assert abs(int(rec[f"{name}/steps"]) - int(cpu["steps"])) <= 1
    np.testing.assert_array_equal(rec[f"{name}/ids"], cpu["ids"])
    d0 = 0.02 if name == "dam_break" else 0.1
    x_rec, x_cpu = rec[f"{name}/x"], cpu["x"]
    new = cpu["ids"] >= int(cpu["capacity"])  # particles created during the run (inflow, feeder): ids follow the atomic order
    if np.any(new):  # compare those as sets of positions, ordered by their lattice cell (d0 / 2)
        def canonical(x):
            k = np.floor(x / (0.5 * d0) + 0.5).astype(np.int64)
            return x[np.lexsort(k.T[::-1])]

        x_rec = np.concatenate([x_rec[~new], canonical(x_rec[new])])
        x_cpu = np.concatenate([x_cpu[~new], canonical(x_cpu[new])])
    err = np.max(np.abs(x_rec - x_cpu))
    assert err < 1e-3 * d0, f"{name}: CPU and CUDA positions differ by {err:.3g} m (card {rec['meta/card']}, warp {rec['meta/warp']})"


def test_short_neighbor_list_warns(device):
    """A Laplacian radius of 3.1 d needs ~140 neighbours per particle: a 64-slot list would send
    nearly every particle to the grid, so the solver says so (and names the parameter)."""
    with pytest.warns(UserWarning, match="neighbor_list_size"):
        warpmps.Simulation("dam_break", device=device, d0=0.02, re_lap_ratio=3.1)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warpmps.Simulation("dam_break", device=device, d0=0.02, re_lap_ratio=3.1, neighbor_list_size=192)


def test_cpu_grid_sized_to_the_domain_changes_nothing():
    """On the CPU the step's hash grid has only the cells the guard box spans (solver.grid_dims;
    clearing 128^3 cells cost 2 ms a step). A query visits the same cells in the same order and a
    cell lists its particles in slot order whatever the dims, so the state after 25 steps of the
    bridge_small scene (logs, inflow, outflow, feeder) is bit-identical to a 128^3 grid's."""
    import warpmps.solver as solver_module

    runs = []
    for full in (False, True):
        with pytest.MonkeyPatch.context() as mp:
            if full:  # the grid every device had before: grid_dim (128) cells on each axis
                mp.setattr(solver_module, "grid_dims", lambda model, cfg, cell: (cfg.grid_dim,) * 3)
            sim = warpmps.Simulation("bridge_small", device="cpu", feeder_start=0.0, log_count=2)
        if full:
            assert sim.solver.grid_dims == (128, 128, 128)
        else:
            dims = sim.solver.grid_dims
            assert all(32 <= d < 128 for d in dims), dims  # the scene spans fewer than 128 cells on every axis
            assert (sim.solver.grid._dim_x, sim.solver.grid._dim_y, sim.solver.grid._dim_z) == dims  # the grid has them
            # the parked slots' layer (far below) falls in z cells that no query from inside the
            # guard box visits (reach: the box's cells and 2 more each side at grid_cell_fraction 1)
            from warpmps.kernels.outflow import PARKED_Z

            cell, lo, hi = sim.solver.cell_size, sim.model.domain_lo, sim.model.domain_hi
            visited = {c % dims[2] for c in range(math.floor(lo[2] / cell) - 2, math.floor(hi[2] / cell) + 3)}
            assert math.floor(float(PARKED_Z) / cell) % dims[2] not in visited
        sim.step(25)
        runs.append([a.numpy().copy() for a in (sim.state.particle_x, sim.state.particle_v, sim.state.particle_p, sim.state.body_q)])
    for got, want in zip(*runs):
        assert np.array_equal(got, want)


def test_every_kernel_is_compiled_forward_only():
    """Nothing differentiates the step, so every warpmps kernel module is built without adjoints
    (enable_backward False): measured on the 2-core CPU (2026-12-18, empty kernel cache), the
    cold build of bridge_small fell from 62-65 s to 40-44 s and of dam_break_small from 32 s to
    25 s, with the step hashes unchanged. A kernel file that forgets the option fails here."""
    import importlib
    import pkgutil

    import warpmps.kernels as kernels

    found = 0
    for info in pkgutil.iter_modules(kernels.__path__):
        mod = importlib.import_module(f"warpmps.kernels.{info.name}")
        for name, k in vars(mod).items():
            if isinstance(k, wp.Kernel):
                found += 1
                assert k.module.options.get("enable_backward") is False, f"warpmps.kernels.{info.name}.{name} is built with adjoints"
    assert found >= 40, found  # the step's kernels and the pair passes (module="unique") were all seen


def _nvrtc_archs():
    try:
        from warp._src import context  # Warp's runtime: the architectures its NVRTC compiles for
    except ImportError:
        return ()
    return tuple(getattr(context.runtime, "nvrtc_supported_archs", ()) or ())


@pytest.mark.skipif(90 not in _nvrtc_archs(), reason="this Warp has no NVRTC for sm_90")
def test_every_kernel_module_compiles_for_cuda(tmp_path):
    """The CUDA code of every kernel module compiles for sm_90 (H100, H200) with the NVRTC in
    Warp's wheel, on a machine without a GPU: the only CUDA check a CPU-only CI can make (the
    CUDA variants of the other tests run where a GPU is). About 30 s on one 2.0 GHz core."""
    import importlib
    import pkgutil

    import warpmps.kernels as kernels
    from warpmps import runtime

    py = [importlib.import_module(f"warpmps.kernels.{m.name}") for m in pkgutil.iter_modules(kernels.__path__)]
    mods = runtime.warp_modules(py)  # those with kernels
    assert len(mods) >= 25, [m.name for m in mods]  # the package's modules and the pair passes' own
    failed = {}
    for m in mods:
        try:
            paths = wp.compile_aot_module(m, arch=90, module_dir=str(tmp_path))
        except Exception as e:  # noqa: BLE001  (every module is tried; the failures are named together)
            failed[m.name] = f"{type(e).__name__}: {e}"[:500]
            continue
        assert paths and all(p.stat().st_size > 0 for p in paths), m.name
    assert not failed, failed
