"""Rigid logs (issue 3): rigidity, free flight, rest, friction, no pass-through, small particles,
many bodies, and the /bodies/ output. Physics tests with the reason for each tolerance inline.
Archimedes (floating_log) is in test_physics.py."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
import warp as wp

import warpmps

from warpmps.bodies import LogParams, box_shape, line_shape, log_shape, quat_from_axis_angle, quat_to_matrix
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.solver import Solver

from support import CPU_KERNELS, NO_CPU_REASON

D0 = 0.1


def free_solver(device, bodies, gravity=(0.0, 0.0, 0.0), sound_speed=30.0, extra=None, margin=50.0, **cfg):
    """Bodies in air with no walls: bodies = [(shape, position, orientation, velocity, angular velocity)]."""
    b = SceneBuilder(D0)
    for shape, pos, q, v, w in bodies:
        b.add_body(shape, pos, q, velocity=v, angular_velocity=w)
    if extra is not None:
        extra(b)
    config = SolverConfig(gravity=gravity, nu=0.0, sound_speed=sound_speed, reorder_interval=0, **cfg)
    model, state = b.finalize(config, sound_speed, device, domain_margin=margin)
    solver = Solver(model, state)
    solver.buffers.time_end.fill_(math.inf)
    return model, state, solver


def body_particles(model, state):
    n = int(state.particle_count.numpy()[0])
    x = state.particle_x.numpy()[:n].astype(np.float64)
    v = state.particle_v.numpy()[:n].astype(np.float64)
    m = (model.particle_density.numpy() * model.particle_volume.numpy())[:n].astype(np.float64)
    return x, v, m, model.particle_body.numpy()[:n], model.particle_kind.numpy()[:n]


def pair_distances(x):
    return np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)


def test_rigidity_tumbling(device):
    """10,000 steps of torque-free tumbling about a non-principal axis: every pairwise distance in the
    log is kept to 1e-5 d0. Positions are rebuilt from the rest shape and a unit quaternion every
    step, so the only error is float32 rounding of x = x_c + R s (|x| < 2 m: ~2e-7 m = 2e-6 d0)."""
    shape = log_shape(LogParams())
    model, state, solver = free_solver(device, [(shape, (0, 0, 0), quat_from_axis_angle((1, 1, 0), 0.4), (0, 0, 0), (3.0, 5.0, 7.0))])
    x0 = body_particles(model, state)[0]
    r0 = pair_distances(x0)
    solver.simulate(10_000)
    solver.check_guard()
    assert int(state.step.numpy()[0]) == 10_000
    x1 = body_particles(model, state)[0]
    assert np.all(np.isfinite(x1))
    q = state.body_q.numpy()[0, 3:].astype(np.float64)
    turned = np.degrees(2 * math.acos(min(1.0, abs(float(np.dot(q, quat_from_axis_angle((1, 1, 0), 0.4)))))))
    assert turned > 10.0, "the log did not tumble"
    err = np.abs(pair_distances(x1) - r0).max() / D0
    assert err <= 1e-5, f"pairwise distances changed by {err:.3g} d0"


def test_free_flight(device):
    """A log thrown with spin: its centroid follows the parabola x0 + v0 t + g t^2 / 2 (relative error
    <= 1e-4 of the displacement after 1 s; the centroid's trapezoidal update is exact for constant g,
    leaving float32 rounding, ~1e-6), and its angular momentum is conserved (<= 1e-3; the
    per-body sums are taken relative to the rigid motion, so round-off is relative to the change)."""
    g = np.array([0.0, 0.0, -9.81])
    v0, w0 = np.array([3.0, 1.0, 4.0]), np.array([1.0, 2.0, 5.0])
    model, state, solver = free_solver(device, [(log_shape(LogParams()), (0, 0, 0), quat_from_axis_angle((1, 1, 0), 0.3), v0, w0)], gravity=g)

    def centroid_and_L():
        x, v, m, _, _ = body_particles(model, state)
        c = (m[:, None] * x).sum(0) / m.sum()
        return c, (m[:, None] * np.cross(x - c, v)).sum(0)

    c0, L0 = centroid_and_L()
    solver.advance_to(1.0)
    assert abs(float(state.time.numpy()[0]) - 1.0) < 1e-9
    c1, L1 = centroid_and_L()
    exact = c0 + v0 + 0.5 * g
    rel = np.linalg.norm(c1 - exact) / np.linalg.norm(exact - c0)
    assert rel <= 1e-4, f"centroid {c1} vs {exact}: relative error {rel:.3g}"
    dl = np.linalg.norm(L1 - L0) / np.linalg.norm(L0)
    assert dl <= 1e-3, f"angular momentum {L0} -> {L1} (relative change {dl:.3g})"
    # the body state agrees with its particles
    np.testing.assert_allclose(state.body_q.numpy()[0, :3], c1, atol=1e-5)  # float32 positions ~2 m: 1e-5 m is ~50 ulp


def test_rest_stays_at_rest(device):
    """A log with roots and small particles (unequal sizes), at rest in air without gravity, with
    the EOS set to give its particles non-zero pressures (tension allowed, beta = 0.5): no
    self-propulsion, since pairs inside one body exert no force. Bound 1e-6 m/s: float32 rounding
    of a sum that is zero in exact arithmetic."""
    shape = log_shape(LogParams(d0=D0, trunk_length=0.6))
    model, state, solver = free_solver(device, [(shape, (0, 0, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 0))], allow_tension=True, beta=0.5)
    steps = 300
    solver.simulate(steps)
    solver.check_guard()
    assert np.count_nonzero(state.particle_p.numpy()[: model.initial_count]) >= 50  # its own pressures are there (72 here)
    u = np.linalg.norm(state.body_v.numpy()[0])
    w = np.linalg.norm(state.body_w.numpy()[0])
    assert u < 1e-6 and w < 1e-6, f"body speed {u:.3g} m/s, spin {w:.3g} rad/s after {steps} steps"
    assert np.max(np.abs(state.particle_v.numpy()[: model.initial_count])) < 1e-6


def slide(device, angle, duration=1.0):
    sim = warpmps.Simulation("friction_slide", device=device, angle=angle, duration=duration)
    sim.run()
    t = sim.series_array("time")
    x = sim.bodies_array("position")[:, 0, 0]
    return sim, t, x


def test_friction_sliding(device):
    """tan(30 deg) > mu = 0.25: the box accelerates at g (sin - mu cos) within 15 % (the issue's bound;
    the contact's particle-scale roughness costs about 9 % here, docs/validation.md). The
    acceleration is fitted to x(t) over 0.2 s <= t <= 1 s, after the initial contact settles."""
    sim, t, x = slide(device, 30.0)
    sel = t >= 0.2
    a_fit = np.polyfit(t[sel], x[sel], 2)[0] * 2.0
    th = math.radians(30.0)
    exact = 9.81 * (math.sin(th) - sim.case.solver.friction_mu * math.cos(th))
    assert abs(a_fit - exact) <= 0.15 * exact, f"a = {a_fit:.3f} m/s^2 vs g (sin - mu cos) = {exact:.3f}"


def test_friction_sticking(device):
    """tan(10 deg) < mu: the box creeps less than 0.5 d0 in 1 s (the issue's bound)."""
    sim, t, x = slide(device, 10.0)
    assert abs(x[-1] - x[0]) < 0.5 * sim.model.d0, f"crept {x[-1] - x[0]:.4f} m"


def min_gap(model, state, pairs_of):
    """Smallest distance over pairs selected by pairs_of(kind, body) -> bool matrix, as a fraction of
    the bound each pair must keep."""
    x, _, _, body, kind = body_particles(model, state)
    d = model.particle_diameter.numpy()[: len(x)].astype(np.float64)
    sel = pairs_of(kind, body)
    r = pair_distances(x)
    small = np.isin(kind, [4, 5])  # small_rigid, small_wall
    # ordinary pairs must keep 0.5 d0; a pair with a small particle keeps half its contact distance
    bound = np.where(small[:, None] | small[None, :], 0.25 * (d[:, None] + d[None, :]), 0.5 * D0)
    return float(np.min(np.where(sel, r / bound, np.inf)))


def test_no_pass_through_logs(device):
    """Two logs driven root-first into each other at 3 m/s (1.5 m/s each): every pair of particles of
    different logs stays at least 0.5 d0 apart (pairs with a small particle: half their contact
    distance), checked every 0.01 s through the impact and rebound."""
    shape = log_shape(LogParams())
    tip = shape.points[:, 0].max()
    gap = 0.3
    a = (shape, (-tip - 0.5 * gap, 0, 0), (0, 0, 0, 1), (1.5, 0, 0), (0, 0, 0))
    b = (shape, (tip + 0.5 * gap, 0.05, 0.02), quat_from_axis_angle((0, 0, 1), math.pi), (-1.5, 0, 0), (0, 0, 0))
    model, state, solver = free_solver(device, [a, b])
    other = lambda kind, body: (body[:, None] >= 0) & (body[None, :] >= 0) & (body[:, None] != body[None, :])  # noqa: E731
    worst = np.inf
    for k in range(1, 41):
        solver.advance_to(0.01 * k)
        worst = min(worst, min_gap(model, state, other))
    v = state.body_v.numpy()
    assert v[0, 0] < 1.0 and v[1, 0] > -1.0, f"the logs did not meet: velocities {v}"
    assert worst >= 1.0, f"closest pair at {worst:.3f} of its bound"


def test_no_pass_through_wall(device):
    """A log driven root-first at 3 m/s into a wall face carrying small wall particles (0.35 d0):
    every (log, wall) pair keeps 0.5 d0 (pairs with a small particle: half their contact distance)."""
    shape = log_shape(LogParams())
    tip = shape.points[:, 0].max()
    xw = tip + 0.2  # first wall layer

    def wall(b):
        ys = (np.arange(-8, 8) + 0.5) * D0
        Y, Z = np.meshgrid(ys, ys, indexing="ij")
        for layer, kind in ((0, "wall"), (1, "dummy"), (2, "dummy")):
            b.add_particles(np.stack([np.full(Y.size, xw + layer * D0), Y.ravel(), Z.ravel()], 1), kind)
        s = 0.35 * D0
        ys = (np.arange(-22, 23)) * s
        Y, Z = np.meshgrid(ys, ys, indexing="ij")
        b.add_particles(np.stack([np.full(Y.size, xw - 0.5 * D0), Y.ravel(), Z.ravel()], 1), "small_wall", diameter=s)

    model, state, solver = free_solver(device, [(shape, (0, 0.03, -0.02), (0, 0, 0, 1), (3.0, 0, 0), (0, 0, 0))], extra=wall)
    assert "small_wall" in model.kinds_present
    against = lambda kind, body: (body[:, None] >= 0) & (body[None, :] < 0)  # noqa: E731
    worst = np.inf
    for k in range(1, 31):
        solver.advance_to(0.01 * k)
        worst = min(worst, min_gap(model, state, against))
    assert state.body_v.numpy()[0, 0] < 0.5, "the log did not hit the wall"
    assert worst >= 1.0, f"closest (log, wall) pair at {worst:.3f} of its bound"


def test_small_particles_do_not_act_on_water(device):
    """Water flowing against a fixed obstacle gives the same water result with or without small wall
    particles on the obstacle's face: they enter no MPS sum. Appended last, they leave every other
    particle's index and neighbour order unchanged, so the results agree to float32 round-off
    (1e-6 m; in practice bit for bit)."""

    def run(with_small):
        d = 0.02
        b = SceneBuilder(d)
        b.add_fluid_block((0, 0, 0), (0.1, 0.06, 0.1), velocity=(0.5, 0, 0))
        b.add_tank((0, 0, 0), (0.3, 0.06, 0.2))
        Y, Z = np.meshgrid(np.arange(0, 0.06, d) + 0.5 * d, np.arange(0, 0.06, d) + 0.5 * d, indexing="ij")
        for layer, kind in ((0, "wall"), (1, "dummy"), (2, "dummy")):  # the obstacle: a plate 0.06 m high
            b.add_particles(np.stack([np.full(Y.size, 0.15 + layer * d), Y.ravel(), Z.ravel()], 1), kind)
        if with_small:
            s = 0.35 * d
            Y, Z = np.meshgrid(np.arange(0.0, 0.06, s) + 0.5 * s, np.arange(0.0, 0.06, s) + 0.5 * s, indexing="ij")
            b.add_particles(np.stack([np.full(Y.size, 0.15 - 0.5 * d), Y.ravel(), Z.ravel()], 1), "small_wall", diameter=s)
        cfg = SolverConfig(sound_speed=20.0, reorder_interval=0)
        model, state = b.finalize(cfg, 20.0, device, domain_margin=0.2)
        solver = Solver(model, state)
        solver.advance_to(0.1)
        n = int(state.particle_count.numpy()[0])
        fluid = model.particle_kind.numpy()[:n] == 0
        x = state.particle_x.numpy()[:n][fluid]
        small = model.particle_kind.numpy()[:n] == 5
        near = 0.0
        if with_small:
            xs = state.particle_x.numpy()[:n][small]
            near = float(np.min(np.linalg.norm(x[:, None] - xs[None], axis=-1)))
        return x, near

    xa, _ = run(False)
    xb, near = run(True)
    assert near < 2.1 * 0.02, "no water came near the small particles: the test would not show anything"
    assert np.max(np.abs(xa - xb)) <= 1e-6


def test_many_bodies(device):
    """2,000 small bodies (boxes of 8 and collinear pairs), 1 m apart, in free flight for 100 steps:
    each centroid follows its parabola (1e-4 m: 100 float32 position updates at up to 13 m from the
    origin round off at most 100 x ulp(13 m) / 2 = 5e-5 m) and each body keeps its shape; the
    collinear ones turn without NaN."""
    rng = np.random.default_rng(5)
    g = np.array([0.0, 0.0, -9.81])
    bodies = []
    for k in range(2000):
        shape = box_shape((0.2, 0.2, 0.2), D0, 700.0) if k % 2 == 0 else line_shape(2, D0, 700.0)
        pos = np.array([k % 13, (k // 13) % 13, k // 169], dtype=np.float64)
        bodies.append((shape, pos, quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 3)), rng.normal(size=3), rng.normal(size=3) * 3))
    model, state, solver = free_solver(device, bodies, gravity=g, margin=20.0)
    q0 = state.body_q.numpy().astype(np.float64)
    v0 = state.body_v.numpy().astype(np.float64)
    x0, _, _, body, _ = body_particles(model, state)
    solver.simulate(100)
    solver.check_guard()
    t = float(state.time.numpy()[0])
    q1 = state.body_q.numpy().astype(np.float64)
    assert np.all(np.isfinite(q1))
    exact = q0[:, :3] + v0 * t + 0.5 * g * t * t
    assert int(solver.buffers.body_contacts.numpy().max()) == 0  # none touched another
    assert np.max(np.abs(q1[:, :3] - exact)) <= 1e-4
    x1 = body_particles(model, state)[0]
    for k in (0, 1, 1998, 1999):
        sel = body == k
        # float32 positions up to 13 m from the origin are spaced 1e-6 m: a distance is off by up to ~2 of those
        np.testing.assert_allclose(pair_distances(x1[sel]), pair_distances(x0[sel]), atol=4e-6)


def test_collinear_body_no_nan(device):
    """A body whose particles are collinear (singular inertia tensor), thrown with spin about every
    axis: it turns only about the axes it has inertia for, with no NaN."""
    model, state, solver = free_solver(device, [(line_shape(5, D0, 700.0), (0, 0, 0), (0, 0, 0, 1), (1, 0, 0), (4.0, 2.0, 1.0))])
    solver.simulate(500)
    solver.check_guard()
    w = state.body_w.numpy()[0].astype(np.float64)
    assert np.all(np.isfinite(state.body_q.numpy())) and np.all(np.isfinite(w))
    axis = quat_to_matrix(state.body_q.numpy()[0, 3:]) @ np.array([1.0, 0.0, 0.0])
    assert abs(np.dot(w, axis)) < 1e-5 * np.linalg.norm(w)  # no spin about its own line (float32)
    np.testing.assert_allclose(np.linalg.norm(w), math.hypot(2.0, 1.0), rtol=1e-4)  # the rest is kept


def test_stage_lists():
    """Body stages exist only in scenes with bodies; friction only with mu > 0; body pressure only with water."""
    assert not {"contact", "friction", "rigid_sum", "body_pressure"} & set(warpmps.Simulation("hydrostatic", device="cpu", d0=0.05).stages)
    st = warpmps.Simulation("friction_slide", device="cpu", length=2.0, width=1.0).stages
    assert {"contact_count", "contact", "friction", "rigid_sum", "rigid_update", "rigid_scatter"} <= set(st) and "body_pressure" not in st
    st = warpmps.Simulation("friction_slide", device="cpu", length=2.0, width=1.0, friction_mu=0.0).stages
    assert "friction" not in st and "contact" in st
    st = warpmps.Simulation("floating_log", device="cpu", d0=0.1, trunk_length=0.6, root_length=0.0, margin=0.2, side_margin=0.2,
                            depth=0.7).stages
    assert st.index("pressure") < st.index("body_pressure") < st.index("pressure_gradient")
    assert st.index("corrector") < st.index("contact") < st.index("rigid_sum") < st.index("rigid_scatter") < st.index("guard")


def test_bodies_in_hdf5(device, tmp_path):
    """/bodies/position [T, K, 3], orientation [T, K, 4] (x, y, z, w), velocity, angular_velocity."""
    sim = warpmps.Simulation("log_drop", device=device, logs=2, trunk_length=0.6, root_length=0.3, duration=0.04, output_interval=0.02)
    sim.run()
    path = tmp_path / "drop.h5"
    sim.write(path)
    with h5py.File(path) as f:
        T = len(f["series/time"])
        assert T == 3
        assert f["bodies/position"].shape == (T, 2, 3) and f["bodies/orientation"].shape == (T, 2, 4)
        assert f["bodies/velocity"].shape == (T, 2, 3) and f["bodies/angular_velocity"].shape == (T, 2, 3)
        q = f["bodies/orientation"][...]
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-6)
        assert f["bodies/position"].attrs["units"] == "m"
        # falling: the centres move down at the end
        assert np.all(f["bodies/velocity"][-1, :, 2] < 0)


def test_rigid_particle_without_body_is_rejected():
    b = SceneBuilder(D0)
    b.add_particles([[0.0, 0.0, 0.0]], "rigid")
    with pytest.raises(ValueError, match="belongs to no body"):
        b.finalize(SolverConfig(sound_speed=10.0), 10.0, "cpu")


@pytest.mark.skipif(not wp.is_cuda_available(), reason="needs CUDA")
@pytest.mark.skipif(not CPU_KERNELS, reason=NO_CPU_REASON)
def test_cpu_cuda_agreement_bodies():
    """The same body runs on CPU and on CUDA (graph replay) agree within float tolerance: a box
    sliding down a 30 degree wall for 0.2 s, centres within 1e-3 m (1 % of d0: atomic sums add in a
    different order on the GPU, and contacts amplify float32 round-off), and a free log within 1e-5 m."""
    res = {}
    for dev in ("cpu", "cuda:0"):
        sim = warpmps.Simulation("friction_slide", device=dev, angle=30.0, duration=0.2)
        sim.run()
        model, state, solver = free_solver(dev, [(log_shape(LogParams()), (0, 0, 0), (0, 0, 0, 1), (3, 1, 4), (1, 2, 5))], gravity=(0, 0, -9.81))
        solver.buffers.time_end.fill_(0.25)
        solver.advance_to(0.25)
        res[dev] = (sim.bodies_array("position")[-1], state.body_q.numpy()[0, :3].astype(np.float64))
    assert np.max(np.abs(res["cpu"][0] - res["cuda:0"][0])) <= 1e-3
    assert np.max(np.abs(res["cpu"][1] - res["cuda:0"][1])) <= 1e-5


def test_reorder_keeps_bodies(device):
    """Reordering particles by cell (every 10 steps here) permutes the rest shapes and body ids with
    them: the sliding box ends where it ends without reordering (1e-4 m: only the order of float32
    sums changes)."""
    ends = []
    for interval in (0, 10):
        sim = warpmps.Simulation("friction_slide", device=device, angle=30.0, duration=0.1, reorder_interval=interval, length=2.0,
                                 width=1.0)
        sim.run()
        ends.append(sim.bodies_array("position")[-1, 0])
        if interval:
            assert sim.solver.reorders > 0
    assert np.max(np.abs(ends[0] - ends[1])) <= 1e-4


def test_unstable_contact_stiffness_is_rejected():
    """A contact spring too stiff for the time step is refused before any work, naming the bound."""
    from warpmps.config import ConfigError

    with pytest.raises(ConfigError, match="contact_stiffness = 100 is above the stable bound"):
        warpmps.Simulation("friction_slide", device="cpu", length=2.0, width=1.0, contact_stiffness=100.0)
    warpmps.Simulation("friction_slide", device="cpu", length=2.0, width=1.0, contact_stiffness=10.0)  # within the bound (~28)
