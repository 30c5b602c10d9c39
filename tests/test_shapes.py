"""Body shapes (warpmps.bodies): the paper's log and the generic shapes, against their definitions."""

import numpy as np
import pytest

from warpmps.bodies import LogParams, body_mass_properties, box_shape, cylinder_shape, line_shape, log_shape
from warpmps.config import ConfigError


def test_paper_log():
    p = LogParams()
    s = log_shape(p)
    d = p.d0
    rigid = s.kinds == "rigid"
    trunk = rigid & (s.points[:, 0] < p.trunk_length)
    # 18 cross-sections of 12 particles (4 x 4 without corners), 0.4 m across
    assert trunk.sum() == 18 * 12
    sec = s.points[trunk & np.isclose(s.points[:, 0], 0.5 * d)]
    assert len(sec) == 12 and np.isclose(np.ptp(sec[:, 1]) + d, 0.4) and np.isclose(np.ptp(sec[:, 2]) + d, 0.4)
    # roots: 4 x 2 rows, reaching 0.6 m beyond the trunk, spreading 1 in 3
    roots = rigid & ~trunk
    assert roots.sum() == 4 * 2 * 6
    assert np.isclose(s.points[:, 0].max() + 0.5 * d, 1.8 + 0.6, atol=0.05)
    r = np.hypot(s.points[roots, 1], s.points[roots, 2])
    x = s.points[roots, 0] - p.trunk_length
    slope = np.polyfit(x, r, 1)[0]
    assert abs(slope - 1 / 3) < 0.02
    # small particles 0.29 d0 between root particles, specific gravity 0.7
    small = s.kinds == "small_rigid"
    assert small.sum() == 4 * 2 * 5 and np.allclose(s.diameters[small], 0.29 * d)
    assert s.density == pytest.approx(700.0)
    # no two particles overlap (closer than half their mean diameter)
    dist = np.linalg.norm(s.points[:, None] - s.points[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    assert np.all(dist >= 0.5 * 0.5 * (s.diameters[:, None] + s.diameters[None, :]))


def test_generic_shapes():
    b = box_shape((0.4, 0.2, 0.3), 0.1, 500.0)
    assert len(b.points) == 4 * 2 * 3 and np.allclose(b.points.mean(0), 0)
    c = cylinder_shape(0.25, 1.0, 0.1, 500.0)
    assert np.all(np.hypot(c.points[:, 1], c.points[:, 2]) <= 0.25 + 1e-9) and len(np.unique(c.points[:, 0])) == 10
    mass, com, inv, inertia = body_mass_properties(c)
    assert mass == pytest.approx(500.0 * 0.001 * len(c.points)) and np.allclose(com, 0, atol=1e-12)
    np.testing.assert_allclose(inv @ inertia, np.eye(3), atol=1e-9)  # full rank: the inverse
    line = line_shape(4, 0.1, 500.0)
    _, _, inv, inertia = body_mass_properties(line)
    assert inv[0, 0] == 0.0 and np.allclose(inv @ inertia @ inv, inv)  # pseudo-inverse, nothing about its axis


def test_log_params_validated():
    with pytest.raises(ConfigError, match="roots"):
        LogParams(roots=20)
    with pytest.raises(ConfigError, match="specific_gravity"):
        LogParams(specific_gravity=0.0)
