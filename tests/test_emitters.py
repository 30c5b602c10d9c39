"""Kernel tests for the particle emitters and the bridge-scene gauges: the soluble-moving-wall inflow
(warpmps/kernels/inflow.py), the outflow (outflow.py), the log feeder (feeder.py), the compaction of
removed slots by Solver.reorder, the channel gauges (channel_gauges.py) and the deck force
(deck_force.py), every kernel launched through warpmps.ops (or the emitter's Stage, or the Solver),
against the brute-force float64 NumPy references of tests/support/reference_emitters.py (written from the
kernels' docstrings).

What is checked: inflow (buffer moved by U dt, particles past x_r turned into water and replaced one
buffer length upstream with fresh ids, counters, capacity overflow -> guard cause 3, nothing after a
guard trip); outflow (each of its seven rules alone, bodies by their centre of mass, parked
positions, counters); feeder (release times in index order, one per launch, the footprint probe:
a release waits while another log is in the footprint above the new log's lowest particle, and is
lifted by the water standing above surface_ref there; placement c + R(q) s, ids, counters, body
state, capacity overflow, guard trip); Solver.reorder (removed slots dropped, data travel with their
ids); column level, section discharge, projected area; deck forces in the three gradient modes.

Scenes are tiny (tens of particles) hand-placed or jittered point sets built with SceneBuilder; the
slot order is shuffled against position and kind, particle ids are permuted where a kernel reads
them, and the models have spare capacity whose inactive slots are given kinds and positions that
would change the answer if a kernel used them (a buffer particle past the release plane, water past
the outflow plane, water at the top of a gauge column, deck walls inside the cloud with huge
pressures). Every test also asserts that it is not vacuous (particles did cross / leave / get
counted, pairs did interact).

Exactness. Bookkeeping (kinds, bodies, ids, counts, counters, guard keys, marks) and values a kernel
only copies (velocities, diameters, densities, pressures, rest offsets, poses) are compared exactly.
Float results use the convention of tests/support/clouds.py: point-wise float32 formulas (x + U dt,
c + R s, z + d/2, the parked position: fewer than ~20 float32 operations) are checked with
|kernel - reference| <= RTOL_POINT * scale, RTOL_POINT = 1e-5 (~100 ulp), scale the size of the
terms (|x| + |U dt|, |c| + |s|, ...); float32 sums over particles (column fill, section discharge,
deck forces: at most a few hundred terms, rounding bounded by N * 6e-8 * scale) are checked with
RTOL_SUM = 1e-4 of the sum of the terms' magnitudes. A wrong factor, sign, member or radius gives
errors of order 1e-2 .. 1 of the scale. No particle sits within BAND = 1e-5 m of a threshold the
test depends on (release plane, outflow planes, column faces and tops, slab faces, cut-off radii:
the float32 error of a coordinate here is ~1e-7 m), so float32 and float64 decide alike.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import warp as wp

from warpmps import ops
from warpmps.bodies import BodyShape, body_mass_properties
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.emitters import Inflow, LogFeeder
from warpmps.model import KIND_BY_CODE, KIND_NAMES
from warpmps.solver import Solver
from warpmps.terms import contact_params
from warpmps.state import COUNTERS

from support import clear_of, f32, make_grid
from support import reference_emitters as ref

D0 = 0.1
C = 20.0
RTOL_SUM = 1e-4  # float32 sums over particles, relative to the sum of the terms' magnitudes (see module doc)
RTOL_POINT = 1e-5  # float32 point-wise formulas (< ~20 operations), relative to their scale (~100 ulp)
BAND = 1e-5  # m: no particle this close to a threshold the test depends on
NO_TRIP = 2147483647  # guard key meaning "no trip" (warpmps.kernels.common.NO_TRIP)
SHIFT = 1 << 28  # guard key = cause * 2^28 + slot
CAPACITY_CAUSE = 3
K = KIND_NAMES

PER_PARTICLE = ("kind", "diameter", "volume", "density", "body", "id", "rest", "x", "v", "p", "n")


def config(**kw):
    return SolverConfig(sound_speed=C, **kw)


# ============================================================================= helpers
def build(x, kinds, device, *, spare, d=None, rho=None, v=None, body=None, bodies=(), cfg=None):
    """A model of the given particles in the given slot order (kinds: names) with ``spare`` free slots;
    ``bodies``: builder body records (log-feeder style, no particles at the start)."""
    b = SceneBuilder(D0)
    n = len(x)
    d = np.full(n, D0) if d is None else d
    rho = np.full(n, 1000.0) if rho is None else rho
    v = np.zeros((n, 3)) if v is None else v
    body = np.full(n, -1) if body is None else body
    for i in range(n):
        b.add_particles(x[i], str(kinds[i]), diameter=d[i], density=rho[i], velocity=v[i], body=int(body[i]))
    b.bodies.extend(bodies)
    model, state = b.finalize(cfg or config(), C, device, capacity=n + spare, require_bodies=False,
                              overlap_fraction=None)  # kernel tests place particles freely
    assert model.capacity == n + spare and int(state.particle_count.numpy()[0]) == n
    return model, state


def arrays(model, state):
    return dict(kind=model.particle_kind, diameter=model.particle_diameter, volume=model.particle_volume, density=model.particle_density,
                body=model.particle_body, id=model.particle_id, rest=model.particle_rest, x=state.particle_x, v=state.particle_v,
                p=state.particle_p, n=state.particle_n)


def snap(model, state, guard_key=None):
    """Host copies of every per-particle array, the count, the counters and the body state."""
    s = {k: a.numpy().copy() for k, a in arrays(model, state).items()}
    s["count"] = int(state.particle_count.numpy()[0])
    s["counters"] = state.counters.numpy().copy()
    for k in ("body_q", "body_v", "body_w", "body_L"):
        s[k] = getattr(state, k).numpy().copy()
    if guard_key is not None:
        s["guard"] = int(guard_key.numpy()[0])
    return s


def assert_same(a, b, slots, what, fields=PER_PARTICLE):
    """The per-particle fields of the given slots are bit-identical in snapshots a and b."""
    slots = np.asarray(slots, np.int64)
    for f in fields:
        same = np.all(a[f][slots] == b[f][slots], axis=tuple(range(1, a[f].ndim)))
        assert np.all(same), f"{what}: {f} changed in slots {slots[~same].tolist()[:10]}"


def assert_snapshots_equal(a, b, what):
    assert_same(a, b, np.arange(len(a["kind"])), what)
    for k in ("count", "guard"):
        if k in a:
            assert a[k] == b[k], f"{what}: {k} changed: {a[k]} -> {b[k]}"
    for k in ("counters", "body_q", "body_v", "body_w", "body_L"):
        assert np.array_equal(a[k], b[k]), f"{what}: {k} changed: {a[k]} -> {b[k]}"


def set_array(arr, values):
    arr.assign(np.asarray(values, dtype=arr.numpy().dtype))


def names(codes):
    return np.array([KIND_BY_CODE[int(c)] for c in codes])


def counters_with(**values):
    c = np.zeros(8, np.int32)
    for k, val in values.items():
        c[COUNTERS[k]] = val
    return c


def assert_point_close(got, want, scale, what):
    err = np.abs(np.asarray(got, np.float64) - np.asarray(want, np.float64)).reshape(len(want), -1).max(axis=1)
    tol = RTOL_POINT * np.asarray(scale, np.float64)
    assert np.all(err <= tol), f"{what}: max |err| / tol = {np.max(err / tol):.3g} (worst slot {int(np.argmax(err / tol))})"


# ============================================================================= inflow
U = (1.5, 0.0, 0.0)  # m/s, along +x
DT = 0.04  # s: U dt = 0.06 m = 0.6 d0
RELEASE_X = 0.0  # m
BUFFER_LENGTH = 0.4  # m: 4 lattice layers


def inflow_scene(device, seed, spare):
    """A 4 x 2 x 2 jittered buffer (x < 0; the first layer straddles x_r - U dt so some of it crosses),
    water downstream, walls and dummies below, all in shuffled slot order; per-particle diameters,
    densities, pressures and number densities differ, so a copy from the wrong slot shows."""
    for attempt in range(50):
        rng = np.random.default_rng(seed + 7919 * attempt)
        g = np.stack(np.meshgrid([-0.35, -0.25, -0.15, -0.05], [0.05, 0.15], [0.05, 0.15], indexing="ij"), -1).reshape(-1, 3)
        buf = g + np.concatenate([rng.uniform(-0.02, 0.02, (len(g), 1)), np.zeros((len(g), 2))], axis=1)
        water = np.column_stack([rng.uniform(0.02, 0.4, 6), rng.uniform(0.0, 0.2, 6), rng.uniform(0.0, 0.2, 6)])
        walls = np.column_stack([rng.uniform(-0.4, 0.4, 6), rng.uniform(0.0, 0.2, 6), np.full(6, -0.05)])
        x = f32(np.concatenate([buf, water, walls]))
        kinds = np.array(["inflow"] * len(buf) + ["fluid"] * 6 + ["wall"] * 3 + ["dummy"] * 3)
        x_new = f32(x[:, 0] + DT * U[0])
        if np.all(np.abs(x_new[kinds == "inflow"] - RELEASE_X) > BAND):
            break
    else:
        raise RuntimeError("no clear case found")
    perm = rng.permutation(len(x))
    x, kinds = x[perm], kinds[perm]
    n = len(x)
    d = f32(D0 * rng.choice([0.7, 1.0, 1.3], n))
    rho = f32(rng.uniform(900.0, 1100.0, n))
    model, state = build(x, kinds, device, spare=spare, d=d, rho=rho, v=f32(rng.normal(0, 0.3, (n, 3))))
    cap = model.capacity
    set_array(state.particle_p, rng.uniform(100.0, 5000.0, cap))
    set_array(state.particle_n, rng.uniform(10.0, 20.0, cap))
    # inactive slots: buffer particles already past the release plane (a kernel that looked at them would convert them)
    kind = model.particle_kind.numpy()
    kind[n:] = K["inflow"]
    set_array(model.particle_kind, kind)
    xs = state.particle_x.numpy()
    xs[n:] = np.column_stack([rng.uniform(0.01, 0.3, cap - n), rng.uniform(0.0, 0.2, cap - n), rng.uniform(0.0, 0.2, cap - n)])
    set_array(state.particle_x, xs)
    set_array(state.dt, [DT, 2.0 * DT])  # dt[0] is the step taken; dt[1] (the unclipped step) must not be used
    state.counters.assign(counters_with(added=11, removed=7, inflow_to_fluid=5, fluid_removed=3, next_id=1000, logs_released=2, pending_removed=1))
    return model, state, n


def solver_stand_in(model, state, guard_key):
    """What an emitter's stage reads of the solver: model, state, the guard key, and the neighbour
    list's stale flag (cleared here, so that a test sees whether the stage set it)."""
    stale = wp.zeros(1, dtype=wp.int32, device=model.device)
    return SimpleNamespace(model=model, state=state, buffers=SimpleNamespace(guard_key=guard_key), neighbors=SimpleNamespace(stale=stale))


def launch_inflow(model, state, guard_key):
    """Runs the inflow stage; returns the neighbour list's stale flag it left."""
    solver_like = solver_stand_in(model, state, guard_key)
    Inflow(RELEASE_X, BUFFER_LENGTH, U).stage(solver_like).run()
    return int(solver_like.neighbors.stale.numpy()[0])


def test_inflow(device):
    model, state, n = inflow_scene(device, 3, spare=12)
    guard = wp.full(1, NO_TRIP, dtype=wp.int32, device=device)
    before = snap(model, state, guard)
    x_new, crossed, moved = ref.inflow_step(before["x"][:n], names(before["kind"][:n]), dt=f32(DT), velocity=U, release_x=RELEASE_X)
    k = int(crossed.sum())
    assert 2 <= k <= 6 and (moved & ~crossed).sum() >= 8, "the case must have buffer particles that cross and ones that do not"
    stale = launch_inflow(model, state, guard)
    after = snap(model, state, guard)

    assert after["guard"] == NO_TRIP
    assert after["count"] == n + k
    assert stale == 1, "a conversion must mark the step's neighbour list stale (water sees other pairs than a buffer particle)"
    want_counters = before["counters"].copy()
    for c in ("added", "inflow_to_fluid", "next_id"):
        want_counters[COUNTERS[c]] += k
    assert np.array_equal(after["counters"], want_counters), f"counters {after['counters']} != {want_counters}"
    u = np.asarray(U, np.float32)
    scale = np.abs(before["x"][:n]).max(axis=1) + abs(DT * U[0])
    # the buffer: moved by U dt, velocity U; the crossed ones are water now; nothing else of theirs changes
    buf = np.nonzero(moved)[0]
    assert_point_close(after["x"][buf], x_new[buf], scale[buf], "buffer positions x + U dt")
    assert np.all(after["v"][buf] == u)
    assert np.all(after["kind"][np.nonzero(crossed)[0]] == K["fluid"])
    assert np.all(after["kind"][np.nonzero(moved & ~crossed)[0]] == K["inflow"])
    assert_same(before, after, buf, "buffer particles", fields=("diameter", "volume", "density", "body", "id", "rest", "p", "n"))
    # every other active particle is untouched
    assert_same(before, after, np.nonzero(~moved)[0], "non-buffer particles")
    # the new buffer particles: one per crossed particle, at x_i(t + dt) - L_b e_x
    new = np.arange(n, n + k)
    src_slots = np.nonzero(crossed)[0]
    want_new = x_new[src_slots] - np.array([BUFFER_LENGTH, 0.0, 0.0])
    dist = np.linalg.norm(after["x"][new][:, None, :] - want_new[None, :, :], axis=-1)
    match = np.argmin(dist, axis=1)
    assert sorted(match.tolist()) == list(range(k)), "the new buffer particles are not one per crossed particle"
    src = src_slots[match]
    assert_point_close(after["x"][new], want_new[match], scale[src] + BUFFER_LENGTH, "new buffer positions x_i - L_b e_x")
    assert np.all(after["kind"][new] == K["inflow"])
    assert np.all(after["body"][new] == -1)
    assert np.all(after["rest"][new] == 0.0)
    assert np.all(after["v"][new] == u)
    for f in ("diameter", "volume", "density", "p", "n"):  # the new particle takes over the crossed one's lattice place
        assert np.array_equal(after[f][new], before[f][src]), f"new buffer particles: {f} not copied from the particle they replace"
    assert sorted(after["id"][new].tolist()) == list(range(1000, 1000 + k)), "fresh ids from counters[next_id]"
    # slots past the new count are untouched
    assert_same(before, after, np.arange(n + k, model.capacity), "inactive slots")
    # the refilled places are at the back of the buffer (it keeps its shape), far from the release plane
    assert np.all(after["x"][new][:, 0] < RELEASE_X - 0.3)


def test_inflow_guard_tripped(device):
    model, state, n = inflow_scene(device, 3, spare=12)
    guard = wp.full(1, 1 * SHIFT + 5, dtype=wp.int32, device=device)
    before = snap(model, state, guard)
    assert ref.inflow_step(before["x"][:n], names(before["kind"][:n]), dt=f32(DT), velocity=U, release_x=RELEASE_X)[1].sum() >= 2
    assert launch_inflow(model, state, guard) == 0, "nothing converted after a trip: the neighbour list stays valid"
    assert_snapshots_equal(before, snap(model, state, guard), "inflow after a guard trip")


def test_inflow_capacity(device):
    model, state, n = inflow_scene(device, 3, spare=1)
    guard = wp.full(1, NO_TRIP, dtype=wp.int32, device=device)
    before = snap(model, state, guard)
    _, crossed, moved = ref.inflow_step(before["x"][:n], names(before["kind"][:n]), dt=f32(DT), velocity=U, release_x=RELEASE_X)
    assert crossed.sum() >= 3, "more particles must cross than there are free slots"
    launch_inflow(model, state, guard)
    after = snap(model, state, guard)
    key = after["guard"]
    assert key // SHIFT == CAPACITY_CAUSE, f"guard key {key}: cause {key // SHIFT}, expected {CAPACITY_CAUSE} (capacity)"
    assert crossed[key % SHIFT], "the key's slot is not one of the particles that needed a slot"
    assert after["count"] == model.capacity
    # no particle lost or duplicated: as many turned into water as were appended (the one free slot)
    converted = int(np.sum(after["kind"][:n][crossed] == K["fluid"]))
    assert converted == 1 and after["kind"][n] == K["inflow"]
    for c in ("added", "inflow_to_fluid", "next_id"):
        assert after["counters"][COUNTERS[c]] == before["counters"][COUNTERS[c]] + 1, c
    assert_same(before, after, np.nonzero(~moved)[0], "non-buffer particles")


# ============================================================================= outflow
PLANES = dict(x_out=1.0, z_out=0.0, x_far=1.5, x_back=-0.5, y_lo=0.02, y_hi=0.28, z_floor=-0.35)  # m
RULE_X = np.array([[1.2, 0.1, -0.1],    # past x_out, below z_out
                   [1.7, 0.1, 0.3],     # beyond x_far (above z_out)
                   [-0.6, 0.1, 0.3],    # upstream of x_back
                   [0.3, 0.01, 0.3],    # y < y_lo
                   [0.3, 0.29, 0.3],    # y > y_hi
                   [0.3, 0.1, -0.38]])  # below z_floor
RULE_OFF = [{"x_out": 1e30}, {"x_far": 1e30}, {"x_back": -1e30}, {"y_lo": -1e30}, {"y_hi": 1e30}, {"z_floor": -1e30}]
"""A water particle that each outflow rule alone removes, and the plane values that switch the rule off."""


def mixed_shape(density=700.0):
    """A small body: 4 rigid particles and 1 small_rigid (0.29 d0) one, not symmetric."""
    pts = np.array([[0.0, 0.0, 0.0], [D0, 0.0, 0.0], [2 * D0, 0.0, 0.0], [D0, D0, 0.0], [0.5 * D0, 0.0, 0.0]])
    return BodyShape(pts, ["rigid", "rigid", "rigid", "rigid", "small_rigid"], [D0, D0, D0, D0, 0.29 * D0], density)


def outflow_scene(device, seed):
    """Water and boundary particles scattered over the planes (one water particle per rule, boundary
    kinds at the same places); five bodies whose particles sit where their centre of mass
    (state.body_q, set apart from them) does not; permuted ids above 1024; inactive slots of water in
    the removal zone."""
    rng = np.random.default_rng(seed)
    # one water particle for each rule alone (and boundary kinds at the same places), then random ones
    rules = np.concatenate([RULE_X, [[1.2, 0.1, 0.1]]])  # the last: past x_out above z_out, kept
    rule_kinds = ["fluid"] * 7 + ["wall", "dummy", "inflow", "small_wall", "removed"] * 2
    rules = np.concatenate([rules, rules[[0, 1, 2, 3, 4, 5, 0, 1, 2, 3]]])
    for attempt in range(50):
        n_rand = 50
        x = np.column_stack([rng.uniform(-0.8, 1.8, n_rand), rng.uniform(0.0, 0.3, n_rand), rng.uniform(-0.4, 0.4, n_rand)])
        kinds = rng.choice(["fluid", "wall", "dummy", "inflow", "small_wall", "removed"], n_rand, p=[0.6, 0.1, 0.1, 0.1, 0.05, 0.05])
        x = np.concatenate([rules, x])
        kinds = np.concatenate([rule_kinds, kinds])
        planes = ((0, 1.0), (2, 0.0), (0, 1.5), (0, -0.5), (1, 0.02), (1, 0.28), (2, -0.35))
        if all(np.all(np.abs(x[:, a] - v) > BAND) for a, v in planes):
            break
    else:
        raise RuntimeError("no clear case found")
    n_loose = len(x)
    b = SceneBuilder(D0)
    shape = mixed_shape()
    # (particle placement, centre of mass in body_q): the kernel must use the latter
    body_cases = [((0.3, 0.1, 0.1), (1.2, 0.1, -0.2)),   # particles inside, com past x_out below z_out -> removed
                  ((1.2, 0.1, -0.3), (1.2, 0.1, 0.2)),   # particles in the removal zone, com above z_out -> kept
                  ((0.0, 0.1, 0.0), (-0.7, 0.1, 0.0)),   # com upstream of x_back -> removed
                  ((1.7, 0.1, 0.2), (0.5, 0.1, -0.3)),   # particles beyond x_far, com inside -> kept
                  ((0.3, 0.1, 0.2), (0.5, 0.3, 0.1))]    # com beyond y_hi -> removed
    order = rng.permutation(n_loose + len(body_cases))
    for o in order:
        if o < n_loose:
            b.add_particles(x[o], str(kinds[o]), velocity=rng.normal(0, 1, 3))
        else:
            b.add_body(shape, body_cases[o - n_loose][0], velocity=rng.normal(0, 1, 3))
    # body indices follow the order add_body was called in: map them back to the cases
    case_of_body = [o - n_loose for o in order if o >= n_loose]
    model, state = b.finalize(config(), C, device, capacity=b.count + 8, require_bodies=True,
                              overlap_fraction=None)  # kernel test: particles placed on top of each other freely
    n, cap = b.count, model.capacity
    q = state.body_q.numpy()
    for k, case in enumerate(case_of_body):
        q[k, :3] = body_cases[case][1]
    set_array(state.body_q, q)
    set_array(model.particle_id, rng.permutation(cap) * 997 + 5)  # ids up to ~1e5: both lattice indices of the park
    set_array(state.particle_p, rng.uniform(100.0, 5000.0, cap))
    set_array(state.particle_n, rng.uniform(10.0, 20.0, cap))
    # inactive slots: water in the removal zone
    kind = model.particle_kind.numpy()
    kind[n:] = K["fluid"]
    set_array(model.particle_kind, kind)
    xs = state.particle_x.numpy()
    xs[n:] = np.column_stack([rng.uniform(1.1, 1.4, cap - n), rng.uniform(0, 0.3, cap - n), rng.uniform(-0.3, -0.1, cap - n)])
    set_array(state.particle_x, xs)
    state.counters.assign(counters_with(added=11, removed=7, inflow_to_fluid=5, fluid_removed=3, next_id=cap, logs_released=2, pending_removed=4))
    return model, state, n


def launch_outflow(model, state, guard):
    ops.launch_outflow(model, state, guard, *(PLANES[k] for k in ("x_out", "z_out", "x_far", "x_back", "y_lo", "y_hi", "z_floor")))


@pytest.mark.parametrize("tripped", [False, True], ids=["run", "tripped"])
def test_outflow(device, tripped):
    model, state, n = outflow_scene(device, 5)
    guard = wp.full(1, 2 * SHIFT + 3 if tripped else NO_TRIP, dtype=wp.int32, device=device)
    before = snap(model, state, guard)
    kinds = names(before["kind"][:n])
    com = before["body_q"][: model.body_count, :3]
    removed, water = ref.outflow_removed(before["x"][:n], kinds, before["body"][:n], com, **PLANES)
    # not vacuous: every rule fires, and every "keep" case is present
    xs = before["x"][:n]
    fl = kinds == "fluid"
    for rule, off in enumerate(RULE_OFF):  # each rule removes a water particle that no other rule removes
        i = int(np.nonzero(np.all(xs == f32(RULE_X[rule]), axis=1) & fl)[0][0])
        assert water[i] and not ref.leaves(xs[i], **dict(PLANES, **off))[0], f"rule {rule}: the case does not isolate the rule"
    assert np.any(fl & ~water & (xs[:, 0] > 1.0)), "water past x_out above z_out is kept"
    assert np.any(~fl & ~np.isin(kinds, ref.BODY) & ref.leaves(xs, **PLANES)), "non-water particles in the removal zone are kept"
    body_removed = removed & np.isin(kinds, ref.BODY)
    assert len(set(before["body"][:n][body_removed])) == 3 and np.any(body_removed & (kinds == "small_rigid")), "three bodies removed"
    assert np.any(np.isin(kinds, ref.BODY) & ~removed & ref.leaves(xs, **PLANES)), "a body whose com is inside keeps its particles"
    assert np.any(body_removed & ~ref.leaves(xs, **PLANES)), "a body whose com is out loses all its particles"

    launch_outflow(model, state, guard)
    after = snap(model, state, guard)
    if tripped:
        assert_snapshots_equal(before, after, "outflow after a guard trip")
        return
    r = np.nonzero(removed)[0]
    got_removed = after["kind"][:n] == K["removed"]
    assert np.array_equal(got_removed, removed | (before["kind"][:n] == K["removed"])), (
        f"removed: kernel {np.nonzero(got_removed & ~removed)[0].tolist()} extra, {np.nonzero(removed & ~got_removed)[0].tolist()} missing")
    assert np.all(after["body"][r] == -1), "a removed particle belongs to no body"
    park = ref.parked_position(before["id"][r], f32(4.0 * model.d_max))
    assert_point_close(after["x"][r], park, np.abs(park).max(axis=1), "parked positions")
    assert np.all(after["v"][r] == 0.0) and np.all(after["p"][r] == 0.0), "a removed particle has no velocity, no pressure"
    assert_same(before, after, r, "removed particles", fields=("diameter", "volume", "density", "id", "rest", "n"))
    assert_same(before, after, np.nonzero(~removed)[0], "kept particles")
    assert_same(before, after, np.arange(n, model.capacity), "inactive slots")
    assert after["count"] == n
    want = before["counters"].copy()
    want[COUNTERS["removed"]] += len(r)
    want[COUNTERS["pending_removed"]] += len(r)
    want[COUNTERS["fluid_removed"]] += int(water.sum())
    assert np.array_equal(after["counters"], want), f"counters {after['counters']} != {want}"
    for k in ("body_q", "body_v", "body_w", "body_L"):
        assert np.array_equal(before[k], after[k])


# ============================================================================= log feeder
SURFACE_REF = 0.2  # m: the feeder lifts a log by how far the water in its footprint stands above this
FEED_CENTRES = [(0.0, 0.0, 0.5), (1.5, 0.0, 0.5), (1.5, 0.1, 0.6)]  # m: body 2's footprint overlaps body 1's place


def random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def feeder_scene(device, seed, spare, times=(0.1, 0.1, 0.3)):
    """len(times) bodies of mixed_shape() with no particle yet, registered as the bridge scene does
    (builder body records), a LogFeeder for them, and a few loose particles: two water particles in
    body 0's footprint (tops 0.25 and 0.345 m: lift 0.145 m), high water just outside it, a high wall
    particle inside it; the last two slots (never filled) hold, inactive, high water in body 0's
    footprint and a log particle in body 2's."""
    rng = np.random.default_rng(seed)
    shape = mixed_shape(650.0)
    mass, _, inv_inertia, _ = body_mass_properties(shape)
    poses = [np.concatenate([FEED_CENTRES[k], random_quat(rng)]) for k in range(len(times))]
    vels = [rng.normal(0.0, 1.0, 3) for _ in times]
    bodies = [{"mass": mass, "inv_inertia": inv_inertia, "q": poses[k], "v": vels[k], "w": np.zeros(3), "L": np.zeros(3),
               "name": f"log_{k}", "volume": shape.volume} for k in range(len(times))]
    x = np.array([[0.05, -0.05, 0.2], [-0.1, 0.1, 0.28], [0.8, 0.0, 2.0], [0.0, 0.0, 1.0], [-0.9, 0.5, 0.0], [0.5, -0.9, 0.1]])
    kinds = np.array(["fluid", "fluid", "fluid", "wall", "dummy", "fluid"])
    d = np.array([D0, 0.13, D0, D0, D0, D0])
    m = len(shape.kinds)
    n = len(x)
    model, state = build(x, kinds, device, spare=len(times) * m + spare, d=d, v=rng.normal(0, 1, (n, 3)), bodies=bodies)
    assert model.body_count == len(times)
    cap = model.capacity
    set_array(state.particle_p, rng.uniform(100.0, 5000.0, cap))
    set_array(state.particle_n, rng.uniform(10.0, 20.0, cap))
    kind, xs, bd = model.particle_kind.numpy(), state.particle_x.numpy(), model.particle_body.numpy()
    kind[cap - 1], xs[cap - 1] = K["fluid"], (0.0, 0.0, 5.0)
    kind[cap - 2], xs[cap - 2], bd[cap - 2] = K["rigid"], FEED_CENTRES[2], 0
    set_array(model.particle_kind, kind)
    set_array(state.particle_x, xs)
    set_array(model.particle_body, bd)
    # body state before release: distinct from the release values, so that the writes show
    nb = len(times)
    set_array(state.body_q, np.tile([9.0, 8.0, 7.0, 0.0, 0.0, 0.0, 1.0], (nb, 1)))
    set_array(state.body_v, np.full((nb, 3), 3.0))
    set_array(state.body_w, np.full((nb, 3), 2.0))
    set_array(state.body_L, np.full((nb, 3), 1.0))
    state.counters.assign(counters_with(added=11, removed=7, inflow_to_fluid=5, fluid_removed=3, next_id=500, pending_removed=1))
    feeder = LogFeeder(shape, list(times), poses, vels, surface_ref=SURFACE_REF)
    return model, state, n, feeder


def feeder_run(model, state, guard, stage, t):
    state.time.assign(np.array([t], np.float64))
    stage.run()
    return snap(model, state, guard)


def footprint(s, feeder, k):
    """(water top, blocked) in body k's footprint over the active particles of snapshot s (reference)."""
    n = s["count"]
    c, e = feeder.release_q[k][:3], feeder.release_extent[k]
    gap = np.abs(np.abs(s["x"][:n, :2] - c[:2]) - e[:2])
    assert np.all(gap > BAND), "a particle sits on the footprint's edge"
    assert np.all(np.abs(s["x"][:n, 2] - (c[2] - e[2])) > BAND), "a particle sits at the footprint's depth"
    return ref.feeder_probe(s["x"][:n], s["diameter"][:n], names(s["kind"][:n]), c, e)


def check_release(before, after, k, feeder, what):
    """Body k's particles appended at the old count, as the feeder's docstring says, lifted by
    max(0, water top in its footprint - surface_ref). Returns the lift (m)."""
    top, blocked = footprint(before, feeder, k)
    assert not blocked
    lift = max(top - SURFACE_REF, 0.0)
    m = feeder.particles_per_body
    base = before["count"]
    slots = np.arange(base, base + m)
    assert after["count"] == base + m, f"{what}: count {after['count']} != {base + m}"
    want = before["counters"].copy()
    want[COUNTERS["added"]] += m
    want[COUNTERS["next_id"]] += m
    want[COUNTERS["logs_released"]] += 1
    assert np.array_equal(after["counters"], want), f"{what}: counters {after['counters']} != {want}"
    assert np.array_equal(after["kind"][slots], feeder.kinds)
    assert np.array_equal(after["diameter"][slots], feeder.diameters)
    np.testing.assert_allclose(after["volume"][slots], f32(feeder.diameters) ** 3, rtol=1e-6)  # d*d*d in float32: <= 2 ulp
    assert np.all(after["density"][slots] == np.float32(feeder.shape.density))
    assert np.all(after["body"][slots] == k)
    next_id = before["counters"][COUNTERS["next_id"]]
    assert after["id"][slots].tolist() == list(range(next_id, next_id + m))
    assert np.array_equal(after["rest"][slots], feeder.rest)
    pose = feeder.release_q[k].astype(np.float64) + np.array([0, 0, lift, 0, 0, 0, 0])
    assert np.array_equal(after["body_q"][k][3:], feeder.release_q[k][3:]), f"{what}: orientation"
    assert_point_close(after["body_q"][k][None, :3], pose[None, :3], [np.abs(pose[:3]).max() + lift], f"{what}: centre of mass c + lift e_z")
    x_want, scale = ref.transform_points(pose, feeder.rest)
    assert_point_close(after["x"][slots], x_want, scale + lift, f"{what}: positions c + lift e_z + R(q) s")
    assert np.all(after["v"][slots] == feeder.release_v[k])
    assert np.all(after["p"][slots] == 0.0) and np.all(after["n"][slots] == 0.0)
    assert np.array_equal(after["body_v"][k], feeder.release_v[k])
    assert np.all(after["body_w"][k] == 0.0) and np.all(after["body_L"][k] == 0.0)
    others = [j for j in range(len(before["body_q"])) if j != k]
    for f in ("body_q", "body_v", "body_w", "body_L"):
        assert np.array_equal(after[f][others], before[f][others]), f"{what}: {f} of another body changed"
    assert_same(before, after, np.r_[np.arange(base), np.arange(base + m, len(before["kind"]))], f"{what}: other slots")
    assert after["guard"] == NO_TRIP
    return lift


def move_slots(state, slots, to):
    xs = state.particle_x.numpy()
    xs[slots] = to
    set_array(state.particle_x, xs)


def test_feeder(device):
    model, state, n, feeder = feeder_scene(device, 7, spare=3)
    guard = wp.full(1, NO_TRIP, dtype=wp.int32, device=device)
    solver_like = solver_stand_in(model, state, guard)
    stage = feeder.stage(solver_like)
    assert all(abs(q[6]) < 0.99 for q in feeder.release_q), "the release poses must be rotated"
    m = feeder.particles_per_body
    for k, q in enumerate(feeder.release_q):  # the footprints the host computes (float32, from the float32 pose)
        np.testing.assert_allclose(feeder.release_extent[k], ref.feeder_extent(q, feeder.rest, feeder.diameters), rtol=1e-5)
    s0 = snap(model, state, guard)
    s = feeder_run(model, state, guard, stage, 0.05)
    assert_snapshots_equal(s0, s, "before the first release time")
    assert int(solver_like.neighbors.stale.numpy()[0]) == 0, "no release: the neighbour list stays valid"
    s1 = feeder_run(model, state, guard, stage, 0.1)  # body 0 due (at its time exactly), body 1 too: one per launch
    assert int(solver_like.neighbors.stale.numpy()[0]) == 1, "a release appends slots: the neighbour list must be marked stale"
    lift = check_release(s, s1, 0, feeder, "first release")
    assert lift == pytest.approx(f32(0.28) + 0.5 * f32(0.13) - SURFACE_REF, abs=1e-6), "the lift comes from the highest water in the footprint"
    s2 = feeder_run(model, state, guard, stage, 0.1)
    assert footprint(s1, feeder, 1)[0] == -np.inf
    check_release(s1, s2, 1, feeder, "second release (due at the same time, no water in its footprint)")
    s3 = feeder_run(model, state, guard, stage, 0.2)
    assert_snapshots_equal(s2, s3, "before the third release time")
    # body 2 is due, but body 1's particles are in its footprint: it waits
    assert footprint(s3, feeder, 2)[1]
    s4 = feeder_run(model, state, guard, stage, 0.35)
    assert_snapshots_equal(s3, s4, "release blocked by another log")
    body1 = np.arange(n + m, n + 2 * m)
    small = body1[feeder.kinds == K["small_rigid"]]
    move_slots(state, body1[feeder.kinds == K["rigid"]], (3.0, 0.0, 0.5))  # all but the small root particle drift away
    s5 = snap(model, state, guard)
    assert footprint(s5, feeder, 2)[1]
    s6 = feeder_run(model, state, guard, stage, 0.35)
    assert_snapshots_equal(s5, s6, "release blocked by a small_rigid particle")
    # the small root particle sinks below the new log's lowest particle (less a diameter): no longer in the way
    c2, e2 = feeder.release_q[2][:3], feeder.release_extent[2]
    move_slots(state, small, (c2[0], c2[1], c2[2] - e2[2] - 0.05))
    s7 = snap(model, state, guard)
    assert not footprint(s7, feeder, 2)[1]
    s8 = feeder_run(model, state, guard, stage, 0.35)
    check_release(s7, s8, 2, feeder, "third release (only a log deep below its footprint)")
    s9 = feeder_run(model, state, guard, stage, 1.0)
    assert_snapshots_equal(s8, s9, "after every body is released")
    assert s9["count"] == n + 3 * m


def test_feeder_capacity_and_guard(device):
    model, state, n, feeder = feeder_scene(device, 8, spare=-2, times=(0.1, 0.2))  # room for one body and 3 particles
    m = feeder.particles_per_body
    assert model.capacity == n + m + 3
    guard = wp.full(1, NO_TRIP, dtype=wp.int32, device=device)
    stage = feeder.stage(solver_stand_in(model, state, guard))
    s0 = snap(model, state, guard)
    s1 = feeder_run(model, state, guard, stage, 0.1)
    check_release(s0, s1, 0, feeder, "release that fits")
    s2 = feeder_run(model, state, guard, stage, 0.25)
    assert s2["guard"] // SHIFT == CAPACITY_CAUSE, f"guard key {s2['guard']}: expected cause {CAPACITY_CAUSE} (capacity)"
    assert_snapshots_equal(s1, dict(s2, guard=s1["guard"]), "release that does not fit")
    # once tripped, nothing is released (even with room: a fresh scene with the key set)
    model, state, n, feeder = feeder_scene(device, 8, spare=3)
    guard = wp.full(1, 0 * SHIFT + 2, dtype=wp.int32, device=device)
    stage = feeder.stage(solver_stand_in(model, state, guard))
    s0 = snap(model, state, guard)
    assert_snapshots_equal(s0, feeder_run(model, state, guard, stage, 1.0), "feeder after a guard trip")


# ============================================================================= reorder compaction
def test_reorder_compaction(device):
    rng = np.random.default_rng(11)
    b = SceneBuilder(D0)
    shape = mixed_shape()
    n_loose = 50
    x = np.column_stack([rng.uniform(-0.8, 1.8, n_loose), rng.uniform(0.0, 0.6, n_loose), rng.uniform(-0.4, 0.6, n_loose)])
    kinds = rng.choice(["fluid", "wall", "dummy", "inflow"], n_loose, p=[0.7, 0.1, 0.1, 0.1])
    d = D0 * rng.choice([0.7, 1.0, 1.3], n_loose)
    for i in range(n_loose):  # bodies in the middle of the slot order
        if i == 20:
            b.add_body(shape, (0.3, 0.3, 0.3), velocity=(0.1, 0.2, 0.3))
        if i == 35:
            b.add_body(shape, (-0.2, 0.1, 0.0), orientation=random_quat(rng), velocity=(0.5, 0.0, 0.0))
        b.add_particles(x[i], str(kinds[i]), diameter=d[i], density=rng.uniform(900, 1100), velocity=rng.normal(0, 1, 3))
    model, state = b.finalize(config(), C, device, capacity=b.count + 10, require_bodies=True,
                              overlap_fraction=None)  # random placement (kernel test)
    n, cap = b.count, model.capacity
    set_array(state.particle_p, rng.uniform(100.0, 5000.0, cap))
    set_array(state.particle_n, rng.uniform(10.0, 20.0, cap))
    solver = Solver(model, state)
    q = state.body_q.numpy()
    q[0, :3] = (1.2, 0.3, -0.2)  # body 0's centre of mass past the outflow: all its particles go
    set_array(state.body_q, q)
    state.counters.assign(counters_with(added=11, removed=7, next_id=cap))
    launch_outflow(model, state, solver.buffers.guard_key)
    before = snap(model, state)
    pending = int(before["counters"][COUNTERS["pending_removed"]])
    removed_slots = np.nonzero(before["kind"][:n] == K["removed"])[0]
    assert pending == len(removed_slots) and pending >= 8, "the outflow must have removed water and a body"
    assert np.any(before["body"][:n] == 1) and not np.any(before["body"][:n] == 0)
    removed_ids = set(before["id"][removed_slots].tolist())
    kept_ids = set(before["id"][:n].tolist()) - removed_ids
    by_id = {int(before["id"][i]): i for i in range(n)}

    solver.reorder()
    after = snap(model, state)
    count = after["count"]
    assert count == n - pending
    assert after["counters"][COUNTERS["pending_removed"]] == 0
    want = before["counters"].copy()
    want[COUNTERS["pending_removed"]] = 0
    assert np.array_equal(after["counters"], want)
    ids = after["id"][:count].tolist()
    assert len(set(ids)) == count and set(ids) == kept_ids, "the remaining ids are not the previous ones minus the removed"
    old = np.array([by_id[i] for i in ids])
    assert np.any(old != np.arange(count)), "the reordering did not permute anything (vacuous)"
    for f in PER_PARTICLE:
        same = np.all(after[f][:count] == before[f][old], axis=tuple(range(1, after[f].ndim)))
        assert np.all(same), f"{f} did not travel with its particle id (slots {np.nonzero(~same)[0].tolist()[:10]})"
    assert not np.any(after["kind"][:count] == K["removed"])
    # the dropped slots (sorted to the end) hold the removed particles
    assert set(after["id"][count:n].tolist()) == removed_ids
    assert np.all(after["kind"][count:n] == K["removed"])
    for k in ("body_q", "body_v", "body_w", "body_L"):
        assert np.array_equal(before[k], after[k])
    # a second reordering with nothing pending keeps every particle
    solver.reorder()
    again = snap(model, state)
    assert again["count"] == count and set(again["id"][:count].tolist()) == kept_ids


# ============================================================================= channel gauges
def test_column_level(device):
    """Column method over a 3 x 2 window of d x d columns; column 4 has logs and no water."""
    x0, y0, dc, nx, ny, z_bed = 0.5, -0.2, 0.1, 3, 2, 0.0
    rng = np.random.default_rng(13)
    for attempt in range(100):
        pts, kinds, d = [], [], []
        for c in range(nx * ny):
            ix, iy = divmod(c, ny)
            centre = np.array([x0 + (ix + 0.5) * dc, y0 + (iy + 0.5) * dc])
            n_water = 0 if c == 4 else int(rng.integers(2, 6))
            for kind, cnt in (("fluid", n_water), ("rigid", 2), ("small_rigid", 1), ("wall", 1), ("dummy", 1), ("inflow", 1), ("removed", 1)):
                for _ in range(cnt):
                    pts.append([*(centre + rng.uniform(-0.35 * dc, 0.35 * dc, 2)), rng.uniform(-0.08, 0.6)])
                    kinds.append(kind)
                    d.append(D0 * rng.choice([0.29, 0.7, 1.0, 1.3]))
        # outside the window (by 0.1 d .. 1 d): high water, logs
        for xy in ([x0 - 0.02, -0.15], [x0 + nx * dc + 0.03, -0.05], [0.6, y0 - 0.01], [0.7, y0 + ny * dc + 0.05]):
            for kind in ("fluid", "rigid"):
                pts.append([*xy, rng.uniform(0.0, 2.0)])
                kinds.append(kind)
                d.append(D0)
        x, kinds, d = f32(np.array(pts)), np.array(kinds), f32(np.array(d))
        top, fill, scale, members = ref.column_level(x, d, kinds, x0=x0, y0=y0, dc=dc, nx=nx, ny=ny, z_bed=z_bed)
        col = (np.floor((x[:, 0] - x0) / dc) * ny + np.floor((x[:, 1] - y0) / dc)).astype(int)
        inside = (x[:, 0] >= x0) & (x[:, 0] < x0 + nx * dc) & (x[:, 1] >= y0) & (x[:, 1] < y0 + ny * dc)
        gap_top = np.abs(x[inside, 2] - top[col[inside]])
        if np.all(np.abs(x[:, 2] - z_bed) > BAND) and np.all(gap_top[np.isfinite(gap_top)] > BAND):
            break
    else:
        raise RuntimeError("no clear case found")
    n = len(x)
    perm = rng.permutation(n)
    x, kinds, d = x[perm], kinds[perm], d[perm]
    top, fill, scale, members = ref.column_level(x, d, kinds, x0=x0, y0=y0, dc=dc, nx=nx, ny=ny, z_bed=z_bed)
    # not vacuous: in some column a log is counted and one above the water is not; water below the bed is not counted;
    # the dry column (4) has logs but no level
    counted = set(i for m in members for i in m)
    logs = np.isin(kinds, ref.BODY) & inside[perm]
    assert any(i in counted for i in np.nonzero(logs)[0]) and any(i not in counted for i in np.nonzero(logs & (x[:, 2] > z_bed))[0])
    assert np.any((kinds == "fluid") & inside[perm] & (x[:, 2] < z_bed))
    assert not np.isfinite(top[4]) and np.all(np.isfinite(np.delete(top, 4)))

    model, state = build(x, kinds, device, spare=6, d=d, body=np.where(np.isin(kinds, ref.BODY), 0, -1))
    # inactive slots: water and logs inside the window, the water high up (it would raise the tops)
    kind = model.particle_kind.numpy()
    kind[n:] = [K["fluid"], K["rigid"]] * 3
    set_array(model.particle_kind, kind)
    xs = state.particle_x.numpy()
    xs[n:] = np.column_stack([rng.uniform(x0, x0 + nx * dc, 6), rng.uniform(y0, y0 + ny * dc, 6), np.tile([3.0, 0.05], 3)])
    xw = wp.array(xs, dtype=wp.vec3, device=device)
    col_top = wp.zeros(nx * ny, dtype=float, device=device)
    col_sum = wp.full(nx * ny, 7.0, dtype=float, device=device)  # the launcher must zero it
    ops.launch_column_level(model, state.particle_count, x0, y0, dc, nx, ny, z_bed, xw, col_top, col_sum)
    got_top, got_fill = col_top.numpy().astype(np.float64), col_sum.numpy().astype(np.float64)
    wet = np.isfinite(top)
    assert np.all(got_top[~wet] == np.float32(-1.0e30)) and np.all(got_fill[~wet] == 0.0), "the dry column has no level"
    assert_point_close(got_top[wet], top[wet], np.abs(top[wet]) + D0, "column tops z + d/2")
    err = np.abs(got_fill - fill)
    assert np.all(err <= RTOL_SUM * scale + 1e-12), f"column fill: kernel {got_fill}, reference {fill}"
    assert np.all(fill[wet] > 0.0)
    level = np.mean(got_fill) / dc**2  # ChannelLevel's gauge value
    assert level == pytest.approx(np.mean(fill) / dc**2, rel=RTOL_SUM)


def test_section_flux(device):
    x_s, length, y0, y1 = 0.3, 0.2, 0.0, 0.4
    rng = np.random.default_rng(17)
    for attempt in range(100):
        n = 80
        x = f32(np.column_stack([rng.uniform(0.0, 0.6, n), rng.uniform(-0.1, 0.5, n), rng.uniform(-0.2, 0.2, n)]))
        if (np.all(np.abs(np.abs(x[:, 0] - x_s) - 0.5 * length) > BAND) and np.all(np.abs(x[:, 1] - y0) > BAND)
                and np.all(np.abs(x[:, 1] - y1) > BAND)):
            break
    else:
        raise RuntimeError("no clear case found")
    kinds = rng.choice(["fluid", "wall", "rigid", "inflow", "removed"], n, p=[0.6, 0.1, 0.1, 0.1, 0.1])
    d = f32(D0 * rng.choice([0.7, 1.0, 1.3], n))
    v = f32(rng.normal([1.0, 0.2, -0.1], 0.5, (n, 3)))
    want, scale, members = ref.section_flux(x, v, d, kinds, x_s=x_s, length=length, y0=y0, y1=y1)
    assert members >= 10
    other, _, _ = ref.section_flux(x, v, d, np.where(kinds == "rigid", "fluid", kinds), x_s=x_s, length=length, y0=y0, y1=y1)
    assert abs(other - want) > 100 * RTOL_SUM * scale, "counting the logs would not show (vacuous case)"
    model, state = build(x, kinds, device, spare=5, d=d, v=v, body=np.where(kinds == "rigid", 0, -1))
    kind = model.particle_kind.numpy()
    kind[n:] = K["fluid"]
    set_array(model.particle_kind, kind)
    xs, vs = state.particle_x.numpy(), state.particle_v.numpy()
    xs[n:] = [x_s, 0.5 * (y0 + y1), 0.0]
    vs[n:] = [1.0e4, 0.0, 0.0]
    flux = wp.full(1, 7.0, dtype=float, device=device)
    ops.launch_section_flux(model, state.particle_count, x_s, length, y0, y1, wp.array(xs, dtype=wp.vec3, device=device),
                            wp.array(vs, dtype=wp.vec3, device=device), flux)
    got = float(flux.numpy()[0])
    assert abs(got - want) <= RTOL_SUM * scale, f"discharge: kernel {got}, reference {want} (scale {scale})"


def test_projected_area(device):
    x0, x1, y0, z0, dc, ny, nz = 1.0, 1.4, 0.0, 0.0, 0.1, 4, 3
    rng = np.random.default_rng(19)
    for attempt in range(200):
        n = 45
        x = f32(np.column_stack([rng.uniform(0.8, 1.6, n), rng.uniform(-0.1, 0.5, n), rng.uniform(-0.1, 0.4, n)]))
        kinds = rng.choice(["rigid", "small_rigid", "fluid", "wall"], n, p=[0.55, 0.15, 0.15, 0.15])
        body = np.where(np.isin(kinds, ref.BODY), rng.integers(0, 4, n), -1)
        # body 4: only outside the x range; one rigid particle of no body
        out = np.nonzero((kinds == "rigid") & ((x[:, 0] < x0 - 0.05) | (x[:, 0] >= x1 + 0.05)))[0]
        body[out[:3]] = 4
        loose = np.nonzero((kinds == "rigid") & (x[:, 0] >= x0) & (x[:, 0] < x1))[0][:1]
        body[loose] = -1
        faces = [(0, x0), (0, x1)] + [(1, y0 + k * dc) for k in range(ny + 1)] + [(2, z0 + k * dc) for k in range(nz + 1)]
        if not all(np.all(np.abs(x[:, a] - v) > BAND) for a, v in faces):
            continue
        mark, flagged = ref.projected_area(x, kinds, body, x0=x0, x1=x1, y0=y0, z0=z0, dc=dc, ny=ny, nz=nz, body_count=5)
        in_x = (x[:, 0] >= x0) & (x[:, 0] < x1)
        in_yz = (x[:, 1] >= y0) & (x[:, 1] < y0 + ny * dc) & (x[:, 2] >= z0) & (x[:, 2] < z0 + nz * dc)
        # a non-rigid particle in range in a cell no log marks (counting it would show)
        cells = (np.floor((x[:, 2] - z0) / dc) * ny + np.floor((x[:, 1] - y0) / dc)).astype(int)
        other = (kinds != "rigid") & in_x & in_yz
        if (2 <= mark.sum() <= ny * nz - 2 and flagged[4] == 0 and flagged[:4].sum() >= 2 and len(loose)
                and np.any((kinds == "rigid") & in_x & ~in_yz) and np.any(other & (mark[np.clip(cells, 0, ny * nz - 1)] == 0))):
            break
    else:
        raise RuntimeError("no suitable case found")
    model, state = build(x, kinds, device, spare=4, body=body)
    # inactive slots: rigid particles of body 4 in range, in unmarked cells
    free = np.resize(np.nonzero(mark == 0)[0], 4)
    kind = model.particle_kind.numpy()
    kind[n:] = K["rigid"]
    set_array(model.particle_kind, kind)
    bd = model.particle_body.numpy()
    bd[n:] = 4
    set_array(model.particle_body, bd)
    xs = state.particle_x.numpy()
    xs[n:] = np.column_stack([np.full(4, 1.2), y0 + (free % ny + 0.5) * dc, z0 + (free // ny + 0.5) * dc])
    cell_mark = wp.full(ny * nz, 9, dtype=wp.int32, device=device)  # the launcher must zero them
    body_in_range = wp.full(5, 9, dtype=wp.int32, device=device)
    ops.launch_projected_area(model, state.particle_count, x0, x1, y0, z0, dc, ny, nz, wp.array(xs, dtype=wp.vec3, device=device),
                              cell_mark, body_in_range)
    assert np.array_equal(cell_mark.numpy(), mark), f"cells: kernel {cell_mark.numpy()}, reference {mark}"
    assert np.array_equal(body_in_range.numpy(), flagged), f"bodies: kernel {body_in_range.numpy()}, reference {flagged}"


# ============================================================================= deck force
DECK_KINDS = ("wall", "dummy", "small_wall")


@pytest.mark.parametrize("mode", [0, 1, 2], ids=["standard", "symmetric", "conservative"])
def test_deck_force(device, mode):
    """A 5 x 5 x 5 jittered lattice (spacing 0.5 d0, jitter +-0.1 d0, diameters {0.29 .. 1.3} d0) of water,
    logs (rigid, small_rigid) and boundaries; the boundary particles above the middle plane are the deck
    (ids in [id_lo, id_hi), given in shuffled order), those below are walls that are not."""
    cfg = config(pressure_gradient=["standard", "symmetric", "conservative"][mode])
    factors = np.array([0.29, 0.35, 0.7, 1.0, 1.3])
    kinds_all = np.array(["fluid", "wall", "dummy", "small_wall", "rigid", "small_rigid", "inflow"])
    for attempt in range(100):
        rng = np.random.default_rng(23 + 7919 * attempt)
        idx = np.stack(np.meshgrid(*[np.arange(5)] * 3, indexing="ij"), -1).reshape(-1, 3)
        x = f32((idx - 2.0) * 0.5 * D0 + np.array([-0.3, -1.2, -0.05]) + rng.uniform(-0.1 * D0, 0.1 * D0, idx.shape))
        n = len(x)
        kinds = rng.choice(kinds_all, n, p=[0.3, 0.15, 0.12, 0.08, 0.17, 0.1, 0.08])
        d = f32(D0 * rng.choice(factors, n))
        re = cfg.re_ratio * d
        if clear_of(x, [np.broadcast_to(re[:, None], (n, n)), 0.5 * (d[:, None] + d[None, :])]):
            break
    else:
        raise RuntimeError("no clear case found")
    deck = np.isin(kinds, DECK_KINDS) & (x[:, 2] > -0.05)
    spare = 8
    cap = n + spare
    # ids: the deck (and 4 inactive deck walls) get [id_lo, id_hi) in shuffled order, everyone else the rest
    id_lo = 40
    n_deck_ids = int(deck.sum()) + 4
    ids = np.empty(cap, np.int64)
    deck_slots = np.r_[np.nonzero(deck)[0], np.arange(n, n + 4)]
    other_slots = np.setdiff1d(np.arange(cap), deck_slots)
    ids[deck_slots] = id_lo + rng.permutation(n_deck_ids)
    ids[other_slots] = rng.permutation(np.r_[np.arange(id_lo), np.arange(id_lo + n_deck_ids, id_lo + n_deck_ids + len(other_slots) - id_lo)])
    id_hi = id_lo + n_deck_ids
    assert len(set(ids.tolist())) == cap

    body = np.where(np.isin(kinds, ref.BODY), rng.integers(0, 3, n), -1)
    model, state = build(x, kinds, device, spare=spare, d=d, body=body, cfg=cfg)
    set_array(model.particle_id, ids)
    p = f32(rng.uniform(500.0, 5000.0, cap))
    p_min = f32(rng.uniform(0.0, 3000.0, cap))
    # inactive slots inside the cloud: 4 deck walls and 4 water / log particles, huge pressures
    kind = model.particle_kind.numpy()
    kind[n:] = [K["wall"]] * 4 + [K["fluid"], K["rigid"]] * 2
    set_array(model.particle_kind, kind)
    xs = state.particle_x.numpy()
    xs[n:] = x[rng.integers(0, n, spare)] + rng.uniform(-0.2 * D0, 0.2 * D0, (spare, 3))
    p[n:] = 1.0e9
    xw = wp.array(xs, dtype=wp.vec3, device=device)
    pw = wp.array(p, dtype=float, device=device)
    pmw = wp.array(p_min, dtype=float, device=device)
    grid = make_grid(model, xw)
    cp = contact_params(model, cfg)
    out = wp.full(2, wp.vec3(7.0, 7.0, 7.0), dtype=wp.vec3, device=device)
    ops.launch_deck_force(model, grid, state.particle_count, cp, mode, id_lo, id_hi, xw, pw, pmw, out)
    got = out.numpy().astype(np.float64)

    consts = dict(mode=mode, re_ratio=cfg.re_ratio, n0=model.n0, n0_grad=model.n0_grad, pressure_scale=f32(cp.pressure_scale),
                  area_factor=f32(cp.area_factor))
    fw, fl, sw, sl, nw, nl = ref.deck_force(x, d, kinds, p[:n], p_min[:n], deck, **consts)
    assert nw >= 30 and nl >= 10, f"too few water-deck ({nw}) or log-deck ({nl}) pairs"
    assert np.abs(got[0] - fw).max() <= RTOL_SUM * sw, f"water on the deck: kernel {got[0]}, reference {fw} (scale {sw:.4g})"
    assert np.abs(got[1] - fl).max() <= RTOL_SUM * sl, f"logs on the deck: kernel {got[1]}, reference {fl} (scale {sl:.4g})"
    # not vacuous: the forces are far from zero, and the deck's dummy / small-wall exclusion (water) and the
    # id range (logs) each change the answer far beyond the tolerance
    assert np.linalg.norm(fw) > 50 * RTOL_SUM * sw and np.linalg.norm(fl) > 50 * RTOL_SUM * sl
    fw_all = ref.deck_force(x, d, kinds, p[:n], p_min[:n], deck, water_kinds_excluded=(), **consts)[0]
    assert np.abs(fw_all - fw).max() > 100 * RTOL_SUM * sw
    fl_all = ref.deck_force(x, d, kinds, p[:n], p_min[:n], np.isin(kinds, DECK_KINDS), **consts)[1]
    assert np.abs(fl_all - fl).max() > 100 * RTOL_SUM * sl
