"""Helpers shared by the tests (and benchmarks/divergence.py): kernel-test utilities, CPU kernel
availability, the round-off perturbation, the shared CI dam-break run.

The support package of the tests, importable as ``support`` because pyproject.toml's
[tool.pytest.ini_options] puts tests/ on the path (``pythonpath = ["tests"]``): this module (the
helpers above), the float64 NumPy references ``support.reference`` (MPS kernels),
``support.reference_rigid`` (contact, friction, rigid bodies), ``support.reference_emitters``
(emitters, bridge gauges), the kernel tests' particle clouds ``support.clouds`` (MPS) and
``support.rigid_clouds`` (contact, friction), and the CPU/CUDA agreement runs
``support.agreement_cases``."""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.kernel
def _probe_kernel(a: wp.array(dtype=float)):
    a[wp.tid()] = 1.0


def cpu_kernels_build():
    """Whether this Warp install can compile kernels for the CPU (some GPU machines' installs
    lack the CPU compiler): tests that need the CPU skip, with this reason, where it cannot."""
    try:
        a = wp.zeros(1, dtype=float, device="cpu")
        wp.launch(_probe_kernel, dim=1, inputs=[a], device="cpu")
        return bool(a.numpy()[0] == 1.0)
    except Exception:
        return False


CPU_KERNELS = cpu_kernels_build()
NO_CPU_REASON = "this Warp install cannot compile CPU kernels"

SENTINEL = 12345.0
"""Pre-filled into outputs: inactive slots must keep it."""


def f32(a):
    """Round to float32 (what the device stores) and return float64."""
    return np.asarray(a, np.float32).astype(np.float64)


def clear_of(x, thresholds):
    """No pair (i != j) with |r_ij - T_ij| <= 1e-6 m + 1e-6 T_ij, for each threshold matrix T
    (broadcast to N x N): no pair sits at a cut-off where float32 and float64 may disagree."""
    x = np.asarray(x, np.float64)
    r = np.linalg.norm(x[None, :, :] - x[:, None, :], axis=-1)
    off = ~np.eye(len(x), dtype=bool)
    for t in thresholds:
        t = np.broadcast_to(np.asarray(t, np.float64), r.shape)
        if np.any(off & (np.abs(r - t) <= 1e-6 + 1e-6 * t)):
            return False
    return True


def make_grid(model, x):
    """The hash grid as the solver builds it."""
    g = model.solver_config.grid_dim
    grid = wp.HashGrid(g, g, g, device=model.device)
    grid.reserve(model.capacity)
    grid.build(x, max(model.params.query_radius, model.params.lap_query_radius))
    return grid


def sentinel_vec3(cap, device):
    return wp.array(np.full((cap, 3), SENTINEL, np.float32), dtype=wp.vec3, device=device)


def assert_close(got, want, scale, rtol, what, kind=None):
    """|got - want| <= rtol * scale per particle (max over components), with the worst listed."""
    got = np.asarray(got, np.float64).reshape(len(want), -1)
    want = np.asarray(want, np.float64).reshape(len(want), -1)
    assert np.all(np.isfinite(got)), f"{what}: non-finite kernel values"
    err = np.abs(got - want).max(axis=1)
    tol = rtol * np.asarray(scale, np.float64)
    bad = np.nonzero(err > tol)[0]
    if len(bad):
        lines = []
        for i in bad[np.argsort(-(err[bad] / np.maximum(tol[bad], 1e-300)))][:8]:
            k = "" if kind is None else f" kind={kind[i]}"
            lines.append(f"  i={i}{k} kernel={got[i]} reference={want[i]} |err|={err[i]:.3g} tol={tol[i]:.3g}")
        raise AssertionError(f"{what}: {len(bad)} of {len(want)} particles off (rtol {rtol:g} of scale)\n" + "\n".join(lines))


def assert_untouched(arr, n, what):
    a = arr.numpy()[n:]
    assert np.all(a == SENTINEL), f"{what}: kernel wrote inactive slots"


def perturb_by_roundoff(sim):
    """Multiply every active particle's coordinates by 1 +- 6e-8 (half a float32 ulp, seeded
    signs): the reference for how much round-off alone grows into over a run (the copy matters:
    on the CPU numpy() is a view)."""
    x = sim.state.particle_x.numpy().copy()
    n = sim.particle_count
    sign = np.random.default_rng(1).choice([-1.0, 1.0], size=(n, 3))
    x[:n] = (x[:n] * (1.0 + 6e-8 * sign)).astype(np.float32)
    sim.state.particle_x.assign(x)


_DAM_BREAK_CI = {}


def dam_break_ci(device):
    """The ``dam_break`` case at its defaults (the CI resolution, a/d0 = 20), run once per device and
    shared by tests/test_physics.py::test_dam_break_front and the resolution study in
    tests/test_study.py (about two minutes on one CPU core): returns the finished Simulation."""
    if device not in _DAM_BREAK_CI:
        import warpmps

        sim = warpmps.Simulation("dam_break", device=device)
        sim.run()
        _DAM_BREAK_CI[device] = sim
    return _DAM_BREAK_CI[device]
