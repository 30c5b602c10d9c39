"""Error vs runtime study (issue 7, part 1): the hydrostatic error falls with resolution, the
dam-break error converges at coarse resolutions (where it rises against the experiment: a strict
xfail records that) and falls from the CI resolution (a/d0 = 20) to a/d0 = 30, the
CSV and PNG are written with the right columns, and ``warpmps study error-vs-runtime`` works.

Sizes are chosen for the CPU suite (2 cores, shared; 2026-12-15): the two hydrostatic runs take
about 20-35 s, the three coarse dam-break runs 35-45 s, the a/d0 = 30 run 4-8 minutes (its a/d0 = 20
partner is shared with tests/test_physics.py), everything else a few seconds. The measured tables are in docs/validation.md.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

import warpmps
from warpmps import study
from warpmps.cli import main as cli_main

# one pytest-xdist worker for the module and tests/test_physics.py::test_dam_break_front, whose
# a/d0 = 20 run (tests/support/__init__.py::dam_break_ci) the resolution study reuses
pytestmark = pytest.mark.xdist_group("dam_break_ci")
from warpmps.config import ConfigError

from support import dam_break_ci  # noqa: E402

# hydrostatic, cheap form: a 0.2 x 0.2 x 0.2 m tank, velocity damping for the whole run (tau = 20 ms,
# so the start lattice stays ordered and the water is at rest within 0.4 s), probes averaged over
# 0.4-0.6 s. The probes are at the case's depths (0.1 and 0.15 m).
HYDRO = dict(length=0.2, width=0.2, damping_time=10.0, damping_tau=0.02, duration=0.6, settle_time=0.4)
HYDRO_D0 = [0.05, 0.025]
DAM_D0 = [0.1 / 4, 0.1 / 6, 0.1 / 9]  # a/d0 = 4, 6, 9 (ratio 1.5)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


_RUNS = {}  # (case, device) -> (rows, out): each study runs once per device, shared by the tests below


def _study(case, d0s, device, tmp_path_factory, **kw):
    key = (case, device, tuple(d0s))
    if key not in _RUNS:
        out = tmp_path_factory.mktemp(f"{case}_{device.replace(':', '_')}_{len(d0s)}")
        _RUNS[key] = (study.error_vs_runtime(case, d0s, device=device, out=str(out), **kw), out)
    return _RUNS[key]


@pytest.fixture
def hydro_study(device, tmp_path_factory):
    return _study("hydrostatic", HYDRO_D0, device, tmp_path_factory, **HYDRO)


@pytest.fixture
def dam_study(device, tmp_path_factory):
    return _study("dam_break", DAM_D0, device, tmp_path_factory)


def test_hydrostatic_error_falls_with_resolution(hydro_study):
    rows, _ = hydro_study
    coarse, fine = rows
    assert coarse["status"] == fine["status"] == "ok"
    assert fine["particles"] > 2 * coarse["particles"] and fine["steps"] > coarse["steps"]
    # Measured (CPU, 2026-12-15): 0.035 at d0 = 0.05 m, 0.0096 at d0 = 0.025 m. Halving d0 from 0.05
    # to 0.025 m cuts the error in every form of the case tried (this damped one, and the case's own
    # undamped 2 s run: 0.019 -> 0.0029); in between it is not monotone (0.083 at d0 = 0.04 m:
    # with 4-6 particles over the depth, where a probe falls relative to the particle layers and
    # the floor changes its reading by up to 10 %), so the test compares d0 and d0 / 2, and asks for
    # a clear fall (a factor 2), not just any decrease.
    assert fine["error"] < 0.5 * coarse["error"], rows
    # and the fine run is within 2 % of rho g h at both probes (measured -1.4 % and -0.5 %)
    assert abs(fine["rel_error_0.1m"]) < 0.02 and abs(fine["rel_error_0.15m"]) < 0.02, fine


def test_dam_break_front_error_converges(dam_study):
    """The study's dam-break metric is the CI test's: RMS relative error over 0.8 <= T <= 3.3."""
    rows, _ = dam_study
    for r in rows:
        assert r["status"] == "ok"
        assert r["points"] >= 4
        assert 0.0 < r["error"] <= 0.10  # the bound, met at every resolution measured (0.024-0.097)
    assert rows[1]["particles"] > 1.5 * rows[0]["particles"] and rows[2]["particles"] > 1.5 * rows[1]["particles"]
    # It converges (to the error of the converged solution against the experiment, about 0.1): with d0
    # refined by 1.5 each time, the change of the error shrinks (measured 0.024, 0.063, 0.085: changes
    # 0.039 then 0.022, a factor 1.8; first order would be 1.5). Bound 1.2: room for round-off of the
    # front (it moves in steps of particles) without accepting a non-converging error.
    e = [r["error"] for r in rows]
    assert abs(e[1] - e[0]) > 1.2 * abs(e[2] - e[1]), e


@pytest.mark.xfail(strict=True, reason="measured: the RMS error against Martin & Moyce RISES with resolution, 0.024 (a/d0 = 4), "
                   "0.049 (5), 0.063 (6), 0.079 (8), 0.085 (9), 0.088 (10), 0.097 (20, the CI case): the simulated front leads the "
                   "experiment (released at once, not by lifting a gate) and coarse runs are slowed by numerical dissipation, "
                   "which hides that lead. It peaks near a/d0 = 20 and falls beyond (0.089 at 30, 0.081 at 40: the test "
                   "below); no pair of resolutions below 20 has a falling error (docs/validation.md).")
def test_dam_break_error_falls_with_resolution(dam_study):
    rows, _ = dam_study
    assert rows[-1]["error"] < rows[0]["error"], rows


DAM_D0_FINE = 0.1 / 30  # against the CI resolution (a/d0 = 20, the run of test_dam_break_front)


def test_dam_break_error_falls_beyond_the_ci_resolution(device, tmp_path_factory):
    """From the CI resolution on, the error against Martin & Moyce falls with resolution.

    Measured on the CPU (2026-12-15): 0.097 at a/d0 = 20, 0.089 at 30, 0.081 at 40 (below 20 it
    rises, see the strict xfail above: the error peaks near a/d0 = 20). The a/d0 = 20 run is the
    one tests/test_physics.py::test_dam_break_front made (shared, same case and defaults), scored
    by the study's own metric; the a/d0 = 30 run takes 4-8 minutes on one CPU core."""
    ci = dam_break_ci(device)
    assert ci.model.d0 == pytest.approx(0.1 / 20) and ci.attrs["column_width"] == pytest.approx(0.1)
    coarse = study.METRICS["dam_break"][1](ci)
    (fine,), _ = _study("dam_break", [DAM_D0_FINE], device, tmp_path_factory)
    assert fine["status"] == "ok" and fine["particles"] > 2 * ci.particle_count
    assert fine["error"] < coarse["error"], (coarse, fine)
    assert fine["error"] <= 0.10  # and within the 10 % bound


def test_csv_and_png_written(hydro_study, dam_study):
    for (rows, out), case in ((hydro_study, "hydrostatic"), (dam_study, "dam_break")):
        path = out / f"{case}_error_vs_runtime.csv"
        with open(path, newline="") as f:
            table = list(csv.DictReader(f))
        cols = list(table[0].keys())
        assert cols[:6] == ["case", "d0", "particles", "steps", "wall_s", "error"] and cols[-1] == "status"
        assert len(table) == len(rows)
        for r, t in zip(rows, table):
            assert float(t["d0"]) == pytest.approx(r["d0"])
            assert int(t["particles"]) == r["particles"] and int(t["steps"]) == r["steps"]
            assert float(t["wall_s"]) > 0 and float(t["error"]) == pytest.approx(r["error"], rel=1e-5)
        if case == "hydrostatic":
            assert {"rel_error_0.1m", "rel_error_0.15m"} <= set(cols)
        else:
            assert "max_abs_rel_error" in cols
        assert study.read_csv(str(path))[0]["particles"] == rows[0]["particles"]
        w, h = png_size(out / f"{case}_error_vs_runtime.png")
        assert w > 300 and h > 200


def test_cli_error_vs_runtime(device, tmp_path, capsys):
    """In-process CLI on a tiny hydrostatic run (0.3 s at d0 = 0.05 m, a couple of seconds)."""
    out = tmp_path / "cli"
    rc = cli_main(["study", "error-vs-runtime", "hydrostatic", "--d0", "0.05", "--device", device, "--out", str(out),
                   "--duration", "0.3", "--set", "settle_time=0.2", "--set", "length=0.2", "--set", "width=0.2", "--quiet"])
    assert rc == 0
    rows = study.read_csv(str(out / "hydrostatic_error_vs_runtime.csv"))
    assert len(rows) == 1 and rows[0]["d0"] == 0.05 and rows[0]["steps"] > 0 and math.isfinite(rows[0]["error"])
    assert png_size(out / "hydrostatic_error_vs_runtime.png")[0] > 300
    assert "| case | d0 |" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["no_such_case", "--d0", "0.05"], ["no_such_case", "hydrostatic"]),
    (["hydrostatic", "--d0", "0.05,abc"], ["--d0"]),
    (["hydrostatic", "--d0", "0.5"], ["d0", "allowed"]),
    (["hydrostatic", "--d0", "0.05", "--set", "no_such_key=1"], ["no_such_key"]),
    (["hydrostatic", "--d0", "0.05", "--set", "d0=0.02"], ["--d0"]),
    (["hydrostatic", "--d0", "0.05", "--device", "tpu"], ["--device"]),
])
def test_cli_bad_input_fails_before_work(tmp_path, capsys, args, words):
    out = tmp_path / "bad"
    rc = cli_main(["study", "error-vs-runtime", *args, "--out", str(out), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert not out.exists()  # validated before anything is written


def test_other_metrics(device):
    """floating_log and friction_slide metrics on tiny runs (a few seconds each): finite, defined."""
    rows = study.error_vs_runtime("friction_slide", [0.1], device=device, warmup=False, length=2.0, width=1.0, duration=0.4)
    r = rows[0]
    assert r["status"] == "ok" and r["exact_acceleration"] == pytest.approx(9.81 * (0.5 - 0.25 * math.sqrt(3) / 2))
    assert np.isfinite(r["acceleration"]) and r["error"] == pytest.approx(abs(r["acceleration"] - r["exact_acceleration"]) / r["exact_acceleration"])
    rows = study.error_vs_runtime("floating_log", [0.1], device=device, warmup=False, trunk_length=0.6, trunk_diameter=0.2,
                                  root_length=0.0, margin=0.2, side_margin=0.2, depth=0.4, duration=0.3)
    r = rows[0]
    assert r["status"] == "ok" and r["specific_gravity"] == 0.7
    assert 0.0 <= r["submerged_fraction"] <= 1.0 and r["error"] == pytest.approx(abs(r["submerged_fraction"] - 0.7))


def test_api_rejects_bad_input():
    with pytest.raises(ConfigError, match="no error metric"):
        study.error_vs_runtime("log_drop", [0.1])
    with pytest.raises(ConfigError, match="d0s"):
        study.error_vs_runtime("hydrostatic", [0.05], d0=0.02)
    with pytest.raises(ConfigError, match="d0 = 0.5 is out of range"):
        study.error_vs_runtime("hydrostatic", [0.05, 0.5])  # every resolution is checked before the first run
    # what the metric needs of the run is checked before any work too
    with pytest.raises(ConfigError, match="settle_time"):
        study.error_vs_runtime("hydrostatic", [0.05], duration=0.1)
    with pytest.raises(ConfigError, match="ends before the last compared point"):
        study.error_vs_runtime("dam_break", [0.025], duration=0.15)
    with pytest.raises(ConfigError, match="does not slide"):
        study.error_vs_runtime("friction_slide", [0.1], angle=10.0)
    assert warpmps.study.error_vs_runtime is study.error_vs_runtime
