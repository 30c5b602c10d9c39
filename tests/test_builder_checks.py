"""SceneBuilder's checks of its input: the initial overlap kernel (ops.launch_overlap: exactly the
particles with a partner closer than fraction (d_i + d_j) / 2, against tests/support/reference.py, on
a cloud with no pair within BAND of the cut), finalize refusing overlapping particles, add_particles
refusing non-finite or non-positive values, and finalize refusing rigid / small_rigid particles of no
registered body (test_finalize_requires_bodies: the contact mass and the body stages need the body).

Clouds: tests/support/clouds.py; the contact constants of solver_config: tests/support/rigid_clouds.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from warpmps import ops
from warpmps.bodies import box_shape, line_shape
from warpmps.builder import SceneBuilder
from warpmps.config import SolverConfig
from warpmps.model import KIND_NAMES

from support import reference as ref
from support.clouds import C, D0, make_cloud, setup
from support.rigid_clouds import solver_config


@pytest.mark.parametrize("fraction", [0.4, 0.7])
def test_overlap(device, fraction):
    """The overlap kernel flags exactly the particles with a partner closer than fraction (d_i + d_j) / 2,
    ignores inactive slots (moved into the cloud by setup) and reports the lowest flagged slot."""
    cfg = SolverConfig(sound_speed=C)
    cloud = make_cloud(83, thresholds=lambda c: [fraction * 0.5 * (c.d[:, None] + c.d[None, :])])
    s = setup(cloud, device, cfg)
    want = ref.overlapping(cloud.x, cloud.d, fraction)
    assert 5 <= np.count_nonzero(want) < s.n  # some flagged, some not (a real test of the cut)
    hits = wp.zeros(1, dtype=wp.int32, device=device)
    first = wp.array([s.cap], dtype=wp.int32, device=device)
    ops.launch_overlap(s.model.device, s.cap, s.grid, s.state.particle_count, fraction, float(cloud.d.max()),
                       s.model.particle_diameter, s.x, hits, first)
    assert int(hits.numpy()[0]) == np.count_nonzero(want)
    assert int(first.numpy()[0]) == int(np.argmax(want))


def test_finalize_refuses_overlapping_particles(device):
    """A water particle placed 0.2 d0 from another is bad input: finalize refuses it, naming both, before
    any Model exists; the same scene without it builds."""
    def scene(extra):
        b = SceneBuilder(D0)
        b.add_fluid_block((0, 0, 0), (0.4, 0.4, 0.4))
        b.add_tank((0, 0, 0), (0.4, 0.4, 0.6))
        if extra:
            b.add_particles([[0.25 + 0.2 * D0, 0.25, 0.25]], "fluid")  # 0.2 d0 from the block particle at (0.25, 0.25, 0.25)
        return b

    cfg = SolverConfig(sound_speed=C)
    model, _ = scene(False).finalize(cfg, C, device)
    n = model.capacity
    with pytest.raises(ValueError, match=r"initial particles \d+ and \d+ overlap: distance 0.02 m < 0.05 m") as e:
        scene(True).finalize(cfg, C, device)
    msg = str(e.value)
    assert "min_fraction = 0.5" in msg and "2 particles have an overlapping partner" in msg
    assert f"and {n} overlap" in msg  # the added particle is the last one, its partner is named first
    with pytest.raises(ValueError, match="min_fraction = 1.5 is out of range: allowed \\(0, 1\\]"):
        scene(True).check_overlaps(1.5)


@pytest.mark.parametrize("kw, words", [
    ({"x": [[0.0, float("nan"), 0.0]]}, "x of particle 0 of this call = [0.0, nan, 0.0]: allowed finite"),
    ({"diameter": 0.0}, "diameter of particle 0 of this call = 0.0: allowed finite and > 0"),
    ({"diameter": [0.1, -0.1]}, "diameter of particle 1 of this call = -0.1: allowed finite and > 0"),
    ({"density": float("inf")}, "density of particle 0 of this call = inf: allowed finite and > 0"),
    ({"velocity": [[0.0, 0.0, 0.0], [1.0, float("nan"), 0.0]]}, "velocity of particle 1 of this call = [1.0, nan, 0.0]: allowed finite"),
])
def test_add_particles_rejects_bad_values(kw, words):
    b = SceneBuilder(D0)
    args = {"x": [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]], "kind": "fluid", **kw}
    with pytest.raises(ValueError) as e:
        b.add_particles(**args)
    assert words in str(e.value)
    assert b.count == 0  # nothing half-added


@pytest.mark.parametrize("kind", ["rigid", "small_rigid"])
def test_finalize_requires_bodies(kind):
    """SceneBuilder.finalize rejects a rigid / small_rigid particle that belongs to no body added with
    add_body (body = -1, or an index past the registered bodies): the contact mass and the body stages
    need its body. require_bodies=False (kernel-only tests) skips the check; proper bodies pass."""
    cfg = solver_config()

    def builder(loose_body=None):
        b = SceneBuilder(D0, rho0=cfg.rho0)
        b.add_particles([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], "wall")
        b.add_particles([[0.0, 0.3, 0.0]], "fluid")
        b.add_body(box_shape((0.2, 0.1, 0.1), D0, 700.0), position=(0.0, 0.6, 0.0))  # 2 particles, slots 3, 4
        if loose_body is not None:
            b.add_particles([[0.6, 0.0, 0.0]], kind, **({} if loose_body == -1 else dict(body=loose_body)))  # slot 5
        b.add_body(line_shape(3, D0, 600.0), position=(1.0, 0.6, 0.0))  # slots 6..8 (2 bodies registered)
        return b

    model, _ = builder().finalize(cfg, C, "cpu")  # every body particle in a registered body
    assert model.body_count == 2
    for loose in (-1, 2, 7):
        with pytest.raises(ValueError, match=r"particle 5 .*belongs to no body"):
            builder(loose).finalize(cfg, C, "cpu")
    model, _ = builder(-1).finalize(cfg, C, "cpu", require_bodies=False)  # kernel-only tests may skip it
    assert int(model.particle_body.numpy()[5]) == -1 and model.particle_kind.numpy()[5] == KIND_NAMES[kind]
    # a particle added into a registered body (index in range) is accepted
    model, _ = builder(1).finalize(cfg, C, "cpu")
    assert int(model.particle_body.numpy()[5]) == 1
