"""warpmps.ensemble: Wilson intervals, the sweep plan, members run serially and on a Dask
LocalCluster, resume, guard trips, the table, probabilities, figures and the ``sweep`` command.

The runs are ``bridge_small`` members of 0.2 s model time with two logs released from t = 0
(feeder_start = 0) and a small release jitter, so that the seed changes the feeder's draws; each
takes about 9 s on one CPU core. ``speed_limit = 0.5`` m/s (the inflow moves at 2.8 m/s) trips the
guard in the first step: those members are the tripped ones. One serial sweep (2 seeds x
speed_limit in [None, 0.5]: 2 runs and 2 trips) is shared by the tests of this module.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest

from support import CPU_KERNELS, NO_CPU_REASON
from warpmps.config import ConfigError
from warpmps.ensemble import DASK_MISSING, Member, Sweep, backwater, blocking, plan, probabilities, table, wilson_interval

CASE = "bridge_small"
GRID = {"log_count": [2], "feeder_start": [0.0], "jitter_position": [0.1], "jitter_yaw": [5.0], "speed_limit": [None, 0.5]}
DURATION = 0.2
TIMING = ("wall_s", "run_wall_s")  # the only columns that may differ between two runs of the same members

needs_cpu = pytest.mark.skipif(not CPU_KERNELS, reason=NO_CPU_REASON)


# ---------------------------------------------------------------------------------- Wilson interval


@pytest.mark.parametrize("k, n, confidence, lo, hi, tol", [
    # Newcombe, R. G. (1998), "Two-sided confidence intervals for the single proportion: comparison
    # of seven methods", Statistics in Medicine 17, 857-872, Table II, method 3 (the Wilson (1927)
    # score interval without continuity correction), 95 %, given to 4 decimals:
    (81, 263, 0.95, 0.2553, 0.3662, 5e-5),
    (15, 148, 0.95, 0.0624, 0.1605, 5e-5),
    (0, 20, 0.95, 0.0, 0.1611, 5e-5),
    (1, 29, 0.95, 0.0061, 0.1718, 5e-5),
    # k = 0 and k = 5 of n = 10 at 95 %: the closed forms z^2 / (n + z^2) = 0.277533 (upper limit for
    # k = 0) and 0.5 -+ z sqrt(n/4 + z^2/4) / (n + z^2) = 0.236593 / 0.763407 (Wilson 1927, eq. for
    # the symmetric case), z = 1.959964
    (0, 10, 0.95, 0.0, 0.2775328, 1e-7),
    (5, 10, 0.95, 0.2365931, 0.7634069, 1e-7),
    # R's prop.test(5, 10, conf.level = 0.9, correct = FALSE) and prop.test(0, 32, correct = FALSE),
    # prop.test(32, 32, correct = FALSE) (the Wilson interval), to 7 decimals:
    (5, 10, 0.90, 0.2692718, 0.7307282, 1e-7),
    (0, 32, 0.95, 0.0, 0.1071792, 1e-7),
    (32, 32, 0.95, 0.8928208, 1.0, 1e-7),
])
def test_wilson_published_values(k, n, confidence, lo, hi, tol):
    got = wilson_interval(k, n, confidence)
    assert got[0] == pytest.approx(lo, abs=tol) and got[1] == pytest.approx(hi, abs=tol), got


def test_wilson_edges_and_bad_input():
    assert wilson_interval(0, 1) == (0.0, pytest.approx(0.7934, abs=1e-4))  # 1.96^2 / (1 + 1.96^2)
    lo, hi = wilson_interval(1, 1)
    assert hi == 1.0 and lo == pytest.approx(1 - 0.7934, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
    for k in range(0, 8):  # symmetric: (k, n) and (n - k, n) mirror about 1/2
        a, b = wilson_interval(k, 7), wilson_interval(7 - k, 7)
        assert a[0] == pytest.approx(1 - b[1], abs=1e-12) and a[1] == pytest.approx(1 - b[0], abs=1e-12)
        assert 0.0 <= a[0] <= k / 7 <= a[1] <= 1.0
    assert wilson_interval(3, 10, 0.99)[1] > wilson_interval(3, 10, 0.95)[1] > wilson_interval(3, 10, 0.5)[1]
    assert wilson_interval(np.int64(3), np.int32(10)) == wilson_interval(3, 10)
    for args, word in [((-1, 10), "k = -1"), ((11, 10), "k = 11"), ((1.0, 10), "k = 1.0"), ((True, 10), "k = True"),
                       ((0, 0), "n = 0"), ((1, 2.0), "n = 2.0"), ((1, 10, 0.0), "confidence = 0.0"), ((1, 10, 1.0), "confidence = 1.0"),
                       ((1, 10, 95), "confidence = 95"), ((1, 10, float("nan")), "confidence = nan")]:
        with pytest.raises(ValueError, match=word):
            wilson_interval(*args)


# ---------------------------------------------------------------------------------- rules


def test_blocking_rule():
    t = np.arange(0.0, 3.01, 0.25)  # 13 output times
    held = np.zeros((len(t), 3), bool)
    held[2:5, 0] = True  # log 0 held 0.5 .. 1.0 s: 0.5 s
    held[6:11, 1] = True  # log 1 held 1.5 .. 2.5 s: 1.0 s -> blocked at 2.5 s
    held[8, 2] = True
    r = blocking(t, held, hold_time=1.0)
    assert r == {"blocked": True, "first_hold_time": 0.5, "blocked_time": 2.5, "longest_hold": 1.0}
    r = blocking(t, held, hold_time=0.5)
    assert r["blocked"] and r["blocked_time"] == 1.0
    r = blocking(t, held, hold_time=1.25)
    assert not r["blocked"] and np.isnan(r["blocked_time"]) and r["first_hold_time"] == 0.5
    r = blocking(t, held, hold_time=0.0)  # held at any one sample
    assert r["blocked"] and r["blocked_time"] == 0.5
    held[7, 1] = False  # a gap restarts the hold
    assert not blocking(t, held, 1.0)["blocked"]
    r = blocking(t, np.zeros((len(t), 2), bool))
    assert not r["blocked"] and np.isnan(r["first_hold_time"]) and np.isnan(r["longest_hold"])


def test_backwater_rise():
    t = np.arange(0.0, 1.01, 0.1)
    level = np.array([0.60, 0.61, 0.59, 0.62, 0.60, 0.61, 0.70, 0.80, 0.75, 0.74, 0.73])
    r = backwater(t, level, [0.35, 0.6])  # reference: the last sample at or before the first release
    assert r["level_reference_time"] == pytest.approx(0.3) and r["level_reference"] == 0.62
    assert r["backwater_rise"] == pytest.approx(0.18) and r["level_upstream_max"] == 0.80
    r = backwater(t, level, [0.4])  # a release at an output time: that sample
    assert r["level_reference_time"] == pytest.approx(0.4) and r["level_reference"] == 0.60
    r = backwater(t, level, [])  # no logs: from the start
    assert r["level_reference_time"] == 0.0 and r["backwater_rise"] == pytest.approx(0.20)
    r = backwater(t, level, [5.0])  # the run ends before the first release: no rise
    assert r["level_reference_time"] == 1.0 and r["backwater_rise"] == 0.0


def test_series_summary_of_other_cases():
    from warpmps.ensemble.sweep import _series_summary

    class Stub:
        series = {"time": [0.0, 0.1, 0.2], "front_position": [0.1, 0.3, 0.2], "force": [np.zeros(3)] * 3}

    assert _series_summary(Stub()) == {"front_position_last": 0.2, "front_position_max": 0.3, "front_position_min": 0.1}


# ---------------------------------------------------------------------------------- plan and bad input


def test_plan_members():
    members = plan(CASE, 2, {"deck_clearance": [1.7, 2.1], "jitter_yaw": [5.0]}, seed0=3)
    assert [(m.index, m.seed, m.params["deck_clearance"]) for m in members] == [(0, 3, 1.7), (1, 3, 2.1), (2, 4, 1.7), (3, 4, 2.1)]
    assert members[0].overrides() == {"deck_clearance": 1.7, "jitter_yaw": 5.0, "seed": 3} and members[1].name == "m0001"
    assert [m.seed for m in plan(CASE, [7, 2], {"jitter_yaw": [5.0]})] == [7, 2]
    assert Member.from_dict(json.loads(json.dumps(members[2].to_dict()))) == members[2]
    assert plan(CASE, 1, {"log_count": [np.int64(3)], "slope": [np.float32(0.025)]})[0].params == {"log_count": 3, "slope": 0.025}
    seedless = plan("dam_break_small", 1, {"d0": [0.01, 0.02]})
    assert [(m.seed, m.params) for m in seedless] == [(None, {"d0": 0.01}), (None, {"d0": 0.02})] and "seed" not in seedless[0].overrides()
    with pytest.warns(UserWarning, match="seeds change nothing"):
        plan(CASE, 2)  # no jitter: every seed gives the same run


@pytest.mark.parametrize("kwargs, message", [
    ({"grid": {"no_such": [1]}}, "unknown parameter 'no_such'"),
    ({"grid": {"deck_clearance": [1.2]}}, "deck_clearance = 1.2 is out of range"),
    ({"grid": {"log_count": [2.5]}}, "log_count = 2.5 has the wrong type"),
    ({"grid": {"deck_clearance": 1.7}}, r"grid\['deck_clearance'\] = 1.7 must be a list"),
    ({"grid": {"deck_clearance": []}}, "at least one value"),
    ({"grid": {"deck_clearance": [1.7, 1.7]}}, "1.7 given twice"),
    ({"grid": {"seed": [1, 2]}}, "'seed' is given by seeds"),
    ({"grid": {"duration": [1.0]}}, "'duration' is the Sweep's duration"),
    ({"grid": [("deck_clearance", [1.7])]}, "must be a dict"),
    ({"seeds": 0}, "seeds = 0"),
    ({"seeds": 2.0}, "seeds = 2.0"),
    ({"seeds": [1, 1]}, "1 given twice"),
    ({"seeds": [-1]}, "-1 is not a seed"),
    ({"seeds": 2, "seed0": -3}, "seed0 = -3"),
    ({"grid": {"deck_x": [1.0, 7.0], "feeder_x": [1.5]}}, r"deck_x = 1.0 is out of range.*\(member m0000 \(seed=0, deck_x=1.0"),
])
def test_plan_refuses_bad_input(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        plan(CASE, **kwargs)


def test_plan_seedless_case_refuses_seeds():
    with pytest.raises(ConfigError, match="no 'seed' parameter"):
        plan("dam_break_small", 3)
    with pytest.raises(ConfigError, match="no 'seed' parameter"):
        plan("dam_break_small", [4])


def test_sweep_refuses_bad_input(tmp_path):
    members = plan(CASE, 1, {"jitter_yaw": [5.0]})
    for kwargs, message in [({"duration": 0.0}, "duration = 0.0"), ({"duration": float("inf")}, "duration = inf"),
                            ({"hold_time": -1.0}, "hold_time = -1.0"), ({"device": "tpu"}, "device = 'tpu'"),
                            ({"workers": 2}, "workers = 2: the number of workers is for scheduler = 'local'"),
                            ({"scheduler": "local", "workers": 0}, "workers = 0"), ({"members": []}, "no member"),
                            ({"members": [members[0], members[0]]}, "distinct"), ({"batch": 0}, r"batch = 0: allowed an integer in \[1, 4096\]"),
                            ({"batch": "all"}, "batch = 'all'"),
                            ({"members": [Member(0, 0, {"deck_clearance": 1.0})]}, "deck_clearance = 1.0 is out of range")]:
        args = dict({"members": members, "duration": 0.1}, **kwargs)
        with pytest.raises(ConfigError, match=message):
            Sweep(CASE, args.pop("members"), args.pop("duration"), tmp_path, **args)
    assert not os.listdir(tmp_path)  # refused before any work


def test_core_imports_without_dask(tmp_path):
    code = ("import sys, warpmps, warpmps.ensemble, warpmps.ensemble.cli, warpmps.ensemble.plots; "
            "assert not any(m == 'dask' or m.startswith(('dask.', 'distributed')) for m in sys.modules), 'dask imported'; "
            "assert 'warp' not in sys.modules, 'warp imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_dask_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now raises ImportError
    sweep = Sweep(CASE, plan(CASE, 1, {"jitter_yaw": [5.0]}), 0.1, tmp_path / "sw", scheduler="local", progress=False)
    with pytest.raises(ImportError) as e:
        sweep.run()
    assert str(e.value) == DASK_MISSING == "the Dask engine needs `pip install warpmps[ensemble]` (dask[distributed])"
    assert not (tmp_path / "sw").exists()  # before any work


# ---------------------------------------------------------------------------------- sweeps (runs)


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """The serial sweep: 2 seeds x speed_limit in [None, 0.5] (members 1 and 3 trip at once)."""
    out = tmp_path_factory.mktemp("ensemble") / "serial"
    members = plan(CASE, 2, GRID)
    sweep = Sweep(CASE, members, DURATION, out, device="cpu", progress=False)
    tab = sweep.run()
    return out, members, sweep, tab


def _final_positions(path):
    with h5py.File(path, "r") as f:
        n = int(f["checkpoint/particle_count"][0])
        return f["checkpoint/particle_x"][:n].copy()


@needs_cpu
def test_serial_sweep_files_and_summaries(serial):
    out, members, sweep, tab = serial
    assert sorted(sweep.ran) == [0, 1, 2, 3]
    assert list(tab["index"]) == [0, 1, 2, 3] and list(tab["seed"]) == [0, 0, 1, 1]
    assert np.isnan(tab["speed_limit"][0]) and tab["speed_limit"][1] == 0.5
    assert list(tab["status"]) == ["ok", "tripped", "ok", "tripped"]
    for i in (1, 3):  # recorded, not raised: the guard's message, the samples up to the last good state
        assert "speed above the limit" in tab["message"][i] and tab["time_end"][i] < DURATION
    for i in (0, 2):  # the others finished
        assert tab["message"][i] == "" and tab["time_end"][i] == pytest.approx(DURATION) and tab["steps"][i] > 100
        assert tab["logs_released"][i] == 1 and tab["logs_upstream"][i] == 1 and not tab["blocked"][i]  # 0.2 s: a log on its way
        assert np.isnan(tab["first_hold_time"][i]) and tab["mass_balance_max"][i] >= 0 and tab["backwater_rise"][i] >= 0
    assert tab["blocked"].dtype == bool and tab["steps"].dtype == np.int64 and tab["status"].dtype.kind == "U"
    for m in members:
        folder = out / "members" / m.name
        assert (folder / "bridge_small.h5").exists() and tab["run_file"][m.index] == f"members/{m.name}/bridge_small.h5"
        d = json.loads((folder / "summary.json").read_text())
        assert d["member"] == json.loads(json.dumps(m.to_dict())) and d["summary"]["status"] == tab["status"][m.index]
    a = tab.attrs
    assert a["case"] == CASE and a["duration"] == DURATION and a["hold_time"] == 1.0 and a["seeds"] == [0, 1]
    assert a["grid"]["speed_limit"] == [None, 0.5] and a["members_total"] == a["members_done"] == 4
    assert a["units"]["backwater_rise"] == "m" and a["columns"][:3] == ["index", "seed", "log_count"]
    with open(out / "sweep.csv") as f:
        lines = f.read().splitlines()
    assert lines[0].split(",")[:7] == ["index", "seed", "log_count", "feeder_start", "jitter_position", "jitter_yaw", "speed_limit"]
    assert len(lines) == 5 and lines[2].startswith("1,0,2,0.0,0.1,5.0,0.5,tripped,")
    assert json.loads((out / "sweep.json").read_text())["members"] == [json.loads(json.dumps(m.to_dict())) for m in members]
    assert not (out / ".warpmps.lock").exists()


@needs_cpu
def test_seeds_change_the_feeder_draws(serial):
    out, members, sweep, tab = serial
    with h5py.File(out / "members/m0000/bridge_small.h5") as f0, h5py.File(out / "members/m0002/bridge_small.h5") as f2, \
            h5py.File(out / "members/m0001/bridge_small.h5") as f1:
        q0, q1, q2 = (f["bodies/position"][0] for f in (f0, f1, f2))  # the release poses (the bodies wait there until released)
        o0, o2 = (f["bodies/orientation"][0] for f in (f0, f2))
    assert np.array_equal(q0, q1)  # seed 0 in both (they differ only in speed_limit)
    assert not np.allclose(q0[:, :2], q2[:, :2]) and not np.allclose(o0, o2)  # seeds 0 and 1: other x, y and yaw draws
    assert np.allclose(q0[:, 2], q2[:, 2], atol=0.05)  # (heights follow the log's yawed shape only)


@needs_cpu
def test_dask_local_cluster_matches_serial(serial, tmp_path):
    pytest.importorskip("distributed")
    out, members, _, ref = serial
    sweep = Sweep(CASE, members, DURATION, tmp_path / "dask", device="cpu", scheduler="local", workers=2, progress=False)
    tab = sweep.run()
    assert sorted(sweep.ran) == [0, 1, 2, 3]
    assert list(tab) == list(ref)
    for col in tab:
        if col in TIMING:
            continue
        a, b = tab[col], ref[col]
        same = np.array_equal(a, b, equal_nan=True) if a.dtype.kind == "f" else np.array_equal(a, b)
        assert same, f"{col}: Dask {a} != serial {b}"
    for m in members:  # each member is deterministic on the CPU: the run files agree bit for bit
        assert np.array_equal(_final_positions(tmp_path / "dask/members" / m.name / "bridge_small.h5"),
                              _final_positions(out / "members" / m.name / "bridge_small.h5"))


@needs_cpu
def test_resume_reruns_only_members_without_summary_and_bit_for_bit(serial, tmp_path):
    out, members, _, ref = serial
    work = tmp_path / "resumed"
    shutil.copytree(out, work)
    before = _final_positions(work / "members/m0002/bridge_small.h5")
    stamps = {p: os.stat(p).st_mtime_ns for p in work.glob("members/*/*") if "m0002" not in str(p)}
    os.remove(work / "members/m0002/summary.json")  # as if the sweep was killed while m0002 ran
    sweep = Sweep(CASE, members, DURATION, work, device="cpu", progress=False)
    tab = sweep.run()
    assert sweep.ran == [2]
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps  # the finished members were not touched
    assert (work / "members/m0002/summary.json").exists()
    assert np.array_equal(_final_positions(work / "members/m0002/bridge_small.h5"), before)  # the same member again: the same run
    for col in tab:
        if col not in TIMING and col != "run_file":
            a, b = tab[col], ref[col]
            assert np.array_equal(a, b, equal_nan=True) if a.dtype.kind == "f" else np.array_equal(a, b), col
    again = Sweep(CASE, members, DURATION, work, device="cpu", progress=False)
    again.run()
    assert again.ran == []  # everything is done: nothing runs


@needs_cpu
def test_sweep_with_other_arguments_is_refused(serial):
    out, members, _, _ = serial
    for kwargs, word in [({"duration": 0.3}, "duration"), ({"hold_time": 0.5}, "hold_time"),
                         ({"members": plan(CASE, 3, GRID)}, "members"), ({"case": "bridge"}, "case")]:
        args = dict({"case": CASE, "members": members, "duration": DURATION}, **kwargs)
        sweep = Sweep(args.pop("case"), args.pop("members"), args.pop("duration"), out, device="cpu", progress=False, **args)
        with pytest.raises(ConfigError, match=f"holds a sweep with other arguments: {word}"):
            sweep.run()


@needs_cpu
def test_probabilities_and_figures(serial, tmp_path):
    out, _, _, tab = serial
    rows = probabilities(tab)  # by the swept parameter: speed_limit
    assert [r["speed_limit"] for r in rows] == [None, 0.5]
    assert {k: rows[0][k] for k in ("n", "tripped", "blocked", "probability")} == {"n": 2, "tripped": 0, "blocked": 0, "probability": 0.0}
    assert (rows[0]["lo"], rows[0]["hi"]) == wilson_interval(0, 2)
    assert rows[0]["rise_min"] <= rows[0]["rise_mean"] <= rows[0]["rise_max"]
    assert rows[1]["n"] == 0 and rows[1]["tripped"] == 2 and np.isnan(rows[1]["probability"])  # tripped members: unknown outcome
    assert probabilities(out, by=[])[0]["n"] == 2
    synthetic = {"status": np.array(["ok"] * 6), "blocked": np.array([1, 1, 0, 0, 0, 1], bool), "backwater_rise": np.arange(6.0),
                 "gap": np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])}
    rows = probabilities(synthetic, by="gap", confidence=0.9)
    assert [(r["gap"], r["n"], r["blocked"], r["rise_mean"]) for r in rows] == [(1.0, 3, 2, 1.0), (2.0, 3, 1, 4.0)]
    assert (rows[0]["lo"], rows[0]["hi"]) == wilson_interval(2, 3, 0.9)
    with pytest.raises(ValueError, match="'nope' is not a column"):
        probabilities(tab, by=["nope"])
    with pytest.raises(ValueError, match="no 'blocked' column"):
        probabilities({"status": np.array(["ok"])})
    from warpmps.ensemble.plots import plot_distributions, plot_probability, plot_rise

    for path in (plot_probability(out, "speed_limit", out=tmp_path / "p.png"), plot_rise(tab, "speed_limit", out=tmp_path / "r.png"),
                 plot_distributions(tab, "speed_limit", out=tmp_path / "d.png")):
        with open(path, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="fields: 'nope'"):
        plot_distributions(tab, "speed_limit", fields=["nope"])


# ---------------------------------------------------------------------------------- the command


def _parser():
    from warpmps.ensemble.cli import add_parser

    p = argparse.ArgumentParser(prog="warpmps")
    add_parser(p.add_subparsers(dest="command"))
    return p


def _cli(argv):
    from warpmps.ensemble.cli import main

    return main(_parser().parse_args(["sweep", *argv]))


@needs_cpu
def test_cli_continues_the_sweep_and_prints_the_table(serial, capsys):
    out, _, _, _ = serial
    stamps = {p: os.stat(p).st_mtime_ns for p in out.glob("members/*/*")}
    argv = [CASE, "--seeds", "2", "--set", "log_count=2", "--set", "feeder_start=0", "--set", "jitter_position=0.1", "--set",
            "jitter_yaw=5", "--set", "speed_limit=none,0.5", "--duration", "0.2", "--out", str(out), "--device", "cpu", "--quiet"]
    assert _cli(argv) == 0  # the same arguments, from text: recognised as the same sweep, nothing to run
    captured = capsys.readouterr()
    assert {p: os.stat(p).st_mtime_ns for p in stamps} == stamps
    lines = captured.out.splitlines()
    assert lines[1].split()[:4] == ["speed_limit", "n", "tripped", "blocked"]
    assert lines[2].split()[:5] == ["None", "2", "0", "0", "0.000"] and lines[3].split()[:4] == ["0.5", "0", "2", "0"]
    assert "4 of 4 members done (0 ran now, 2 stopped by the guard)" in captured.err


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0"], "--seeds = 0"),
    (["--set", "no_such=1"], "unknown parameter 'no_such'"),
    (["--set", "deck_clearance=1.2,1.8"], "deck_clearance = 1.2 is out of range"),
    (["--set", "log_count=2.5"], "log_count = '2.5' is not a valid int"),
    (["--set", "log_count=2", "--set", "log_count=3"], "given twice"),
    (["--set", "deck_clearance"], "must be NAME=V1,V2"),
    (["--set", "deck_clearance=1.7,,2.0"], "none empty"),
    (["--set", "seed=3"], "--seeds N"),
    (["--duration", "0"], "--duration = 0.0"),
    (["--hold-time", "-1"], "--hold-time = -1.0"),
    (["--workers", "2", "--scheduler", "serial"], "--workers = 2"),
    (["--device", "tpu"], "--device = 'tpu'"),
    (["--batch", "0"], "--batch = 0: allowed an integer in [1, 4096]"),
    (["--batch", "two"], "--batch = 'two': allowed an integer >= 1 or auto"),
])
def test_cli_bad_input(argv, message, tmp_path, capsys):
    assert _cli([CASE, "--out", str(tmp_path / "sw"), "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpmps: error: ") and message in err[0], err
    assert not (tmp_path / "sw").exists()


def test_cli_seedless_case_and_tuple_values(tmp_path, capsys):
    assert _cli(["dam_break_small", "--seeds", "2", "--out", str(tmp_path / "sw")]) == 2
    assert "no 'seed' parameter" in capsys.readouterr().err
    from warpmps.ensemble.cli import parse_grid

    assert parse_grid(["gravity=0,0,-9.81;0,0,-9", "sound_speed=none,20"], "dam_break_small") == {
        "gravity": [(0.0, 0.0, -9.81), (0.0, 0.0, -9.0)], "sound_speed": [None, 20.0]}


def test_failed_member_is_reported_and_retried_and_interrupt_keeps_the_finished(tmp_path, monkeypatch):
    """The serial engine's bookkeeping with a stand-in for run_member (no runs)."""
    import warpmps.ensemble.sweep as sw

    calls = []

    def fake(case, member, duration, out_dir, device=None, hold_time=1.0, progress=False):
        calls.append(member.index)
        if member.index == 1 and fail[0]:
            raise RuntimeError("disk on fire")
        if member.index == 2 and interrupt[0]:
            raise KeyboardInterrupt
        return {"status": "ok", "message": "", "blocked": member.index == 0, "backwater_rise": 0.1 * member.index, "time_end": duration}

    monkeypatch.setattr(sw, "run_member", fake)
    members = plan(CASE, 3, {"jitter_yaw": [5.0]})
    fail, interrupt = [True], [False]
    with pytest.raises(sw.SweepError, match=r"1 of 3 members failed \(m0001 \(seed=1, jitter_yaw=5.0\): RuntimeError: disk on fire\)") as e:
        Sweep(CASE, members, 0.1, tmp_path, progress=False).run()
    assert list(e.value.failed) == [1] and calls == [0, 1, 2]
    assert list(table(tmp_path)["index"]) == [0, 2] and not (tmp_path / "members/m0001/summary.json").exists()
    fail[0] = False
    assert Sweep(CASE, members, 0.1, tmp_path, progress=False).run()["index"].tolist() == [0, 1, 2] and calls[3:] == [1]
    os.remove(tmp_path / "members/m0001/summary.json")
    os.remove(tmp_path / "members/m0002/summary.json")
    interrupt[0] = True
    with pytest.raises(KeyboardInterrupt):
        Sweep(CASE, members, 0.1, tmp_path, progress=False).run()
    assert calls[4:] == [1, 2] and (tmp_path / "members/m0001/summary.json").exists() and not (tmp_path / ".warpmps.lock").exists()
    rows = probabilities(tmp_path, by=[])
    assert rows[0]["n"] == 2 and rows[0]["blocked"] == 1 and rows[0]["rise_max"] == pytest.approx(0.1)


def test_cli_refuses_a_device_that_is_not_here(tmp_path, capsys):
    from warpmps import runtime

    if runtime.init().is_cuda_available():
        pytest.skip("CUDA is present here")
    assert _cli([CASE, "--out", str(tmp_path / "sw"), "--quiet", "--device", "cuda", "--set", "log_count=0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("warpmps: error: --device = 'cuda' was asked for but no CUDA device is available")
    assert not (tmp_path / "sw").exists()


def test_one_worker_per_gpu():
    """A CUDA sweep on a machine with several GPUs puts worker k on cuda:(k mod GPUs); a named
    device, the CPU, or a single GPU are left as they are."""
    from warpmps.ensemble.sweep import pick_device

    assert [pick_device("cuda", k, 4) for k in range(6)] == ["cuda:0", "cuda:1", "cuda:2", "cuda:3", "cuda:0", "cuda:1"]
    assert pick_device(None, 3, 2) == "cuda:1"
    assert pick_device("cuda:2", 0, 4) == "cuda:2" and pick_device("cpu", 1, 4) == "cpu" and pick_device("cuda", 5, 1) == "cuda"


def test_auto_scheduler_picks_a_local_cluster_only_where_it_helps(tmp_path, monkeypatch):
    """scheduler="auto" (the command line's default): a LocalCluster when Dask is installed and the
    cluster would have 2 or more workers (here: CPU cores), else serial, saying why."""
    import warpmps.ensemble.sweep as sw

    members = plan(CASE, 1, {"jitter_yaw": [5.0]})
    monkeypatch.setattr(sw.os, "cpu_count", lambda: 2)
    s = Sweep(CASE, members, 0.1, tmp_path / "a", device="cpu", scheduler="auto", progress=False)
    assert s.scheduler == "local" and s.engine == "a Dask LocalCluster of 2 worker processes"
    s = Sweep(CASE, members, 0.1, tmp_path / "a", device="cpu", scheduler="auto", workers=3, progress=False)
    assert s.scheduler == "local" and "3 worker" in s.engine
    monkeypatch.setattr(sw.os, "cpu_count", lambda: 1)
    s = Sweep(CASE, members, 0.1, tmp_path / "a", device="cpu", scheduler="auto", progress=False)
    assert s.scheduler is None and "one CPU core" in s.engine
    monkeypatch.setattr(sw.os, "cpu_count", lambda: 8)

    def no_dask():
        raise ImportError("no distributed")

    monkeypatch.setattr(sw, "_import_dask", no_dask)
    s = Sweep(CASE, members, 0.1, tmp_path / "a", device="cpu", scheduler="auto", progress=False)
    assert s.scheduler is None and "Dask is not installed" in s.engine
    assert Sweep(CASE, members, 0.1, tmp_path / "a", device="cpu", progress=False).engine.startswith("serial")  # the Python default


@needs_cpu
def test_batched_sweep_matches_serial(serial, tmp_path):
    """batch=2: the two seeds of each parameter point run as one batch (warpmps.batch); at the
    second point (speed_limit 0.5) both members trip at their first step, as they do alone. Each
    member's row is the serial one's where round-off cannot change it (status, steps, end time,
    logs released and their fates, particle counts), and its levels agree to 1 % of d0 (the batch
    sums in another order: tests/test_batch.py bounds the positions by a round-off perturbation)."""
    out, members, _, ref = serial
    sweep = Sweep(CASE, members, DURATION, tmp_path / "batched", device="cpu", progress=False, batch=2)
    assert [[m.index for m in g] for g in sweep.groups(members)] == [[0, 2], [1, 3]]
    tab = sweep.run()
    assert sorted(sweep.ran) == [0, 1, 2, 3]
    assert list(tab["batch_size"]) == [2, 2, 2, 2] and list(ref["batch_size"]) == [1, 1, 1, 1]
    for col in ("status", "steps", "time_end", "particles", "logs_released", "logs_held", "logs_passed"):
        if col in tab:
            assert np.array_equal(tab[col], ref[col]), f"{col}: batched {tab[col]} != serial {ref[col]}"
    d0 = 0.1  # bridge_small's d0 (m)
    ok = tab["status"] == "ok"
    assert np.allclose(tab["level_upstream_max"][ok], ref["level_upstream_max"][ok], atol=1e-2 * d0)
    assert all(str(m).startswith("guard stopped") for m in tab["message"][~ok])
    for k in range(4):  # each member's own run file, its series as long as the serial member's
        with h5py.File(tmp_path / f"batched/members/m{k:04d}/bridge_small.h5") as f, h5py.File(out / f"members/m{k:04d}/bridge_small.h5") as g:
            assert np.array_equal(f["series/time"][...], g["series/time"][...])


# ---------------------------------------------------------------------------------- batched path, with stand-ins (no runs)


class _FakeSim:
    alive = None  # a WeakSet of the stand-ins not yet freed

    def __init__(self, member):
        self.member = member
        _FakeSim.alive.add(self)


@pytest.fixture
def fake_batch(monkeypatch):
    """run_batch's collaborators replaced: _prepare_member (member 2 fails to build when asked),
    warpmps.batch.Batch (its run raises KeyboardInterrupt at the chunk named in ``interrupt_at``),
    auto_batch_size (2, recording how many built members are alive when it is asked) and the
    summary. Returns the record."""
    import weakref

    import warpmps.batch as wb
    import warpmps.ensemble.sweep as sw

    _FakeSim.alive = weakref.WeakSet()
    rec = {"built": [], "alive_at_size": [], "batches": [], "bad": {2}, "interrupt_at": None}

    def prepare(case, m, duration, out_dir, device):
        rec["built"].append(m.index)
        if m.index in rec["bad"]:
            raise ValueError(f"member {m.index} cannot be built")
        return _FakeSim(m), None, None

    class FakeBatch:
        def __init__(self, sims):
            self.sims = sims

        def run(self, duration, progress=False, outputs=None, on_output=None):
            rec["batches"].append([s.member.index for s in self.sims])
            if rec["interrupt_at"] == len(rec["batches"]):
                raise KeyboardInterrupt
            return [None] * len(self.sims)

    def size(sim, wanted, device=None):
        import gc

        gc.collect()
        rec["alive_at_size"].append(len(_FakeSim.alive))
        return min(2, wanted)

    def summarise(sim, r, trip, fates_at, hold_time, out_dir, wall, batch_size=1):
        return {"status": "ok", "message": "", "blocked": False, "backwater_rise": 0.0, "batch_size": batch_size}

    def run_prepared(prepared, duration, hold_time, out_dir, t0, progress=False):
        rec["batches"].append([prepared[0].member.index])
        return summarise(prepared[0], None, None, None, hold_time, out_dir, 0.0)

    monkeypatch.setattr(sw, "_prepare_member", prepare)
    monkeypatch.setattr(sw, "_summarise", summarise)
    monkeypatch.setattr(sw, "_run_prepared", run_prepared)
    monkeypatch.setattr(wb, "Batch", FakeBatch)
    monkeypatch.setattr(wb, "auto_batch_size", size)
    monkeypatch.setattr(wb, "check_members", lambda sims: None)
    return rec


def test_a_member_that_fails_to_build_fails_alone(fake_batch, tmp_path):
    """Member 2 of 0-4 fails to build: it alone is failed; 0 and 1 form a batch, 3 and 4 the next
    (each member built once; before, the failure was blamed on the batch's first member and every
    member ahead of the bad one failed with it, on every rerun)."""
    from warpmps.ensemble.sweep import _Failure, run_batch

    members = [Member(k, k, {}) for k in range(5)]
    chunks = []
    done = run_batch(CASE, members, 0.1, tmp_path, device="cpu", batch="auto", on_done=chunks.append)
    failed = [m.index for m, s in done if isinstance(s, _Failure)]
    assert failed == [2] and "member 2 cannot be built" in dict((m.index, s) for m, s in done)[2]
    assert fake_batch["built"] == [0, 1, 2, 3, 4] and fake_batch["batches"] == [[0, 1], [3, 4]]
    assert sorted(m.index for m, s in done if not isinstance(s, _Failure)) == [0, 1, 3, 4]
    assert [[m.index for m, _ in c] for c in chunks] == [[0, 1], [2], [3, 4]], "each batch handed back as it ends"
    # the next batch's size is measured with the last batch freed: only its own first member alive
    assert fake_batch["alive_at_size"] == [1, 1]


def test_a_killed_batched_sweep_keeps_its_finished_batches(fake_batch, tmp_path, monkeypatch):
    """batch = "auto" puts a parameter point's members in one task that runs them in batches of
    the device's size: each batch's summaries are written as it ends, so a sweep interrupted in
    its second batch keeps the first, and the rerun runs only the others."""
    import warpmps.ensemble.sweep as sw

    monkeypatch.setattr(sw, "_gpu_count", lambda: 1)  # a CUDA machine: "auto" stays "auto"
    fake_batch["bad"] = set()
    members = plan(CASE, 4, {"jitter_yaw": [5.0]})
    fake_batch["interrupt_at"] = 2
    with pytest.raises(KeyboardInterrupt):
        Sweep(CASE, members, 0.1, tmp_path, progress=False, batch="auto").run()
    assert fake_batch["batches"] == [[0, 1], [2, 3]]
    assert sorted(os.listdir(tmp_path / "members")) == ["m0000", "m0001"] and list(table(tmp_path)["index"]) == [0, 1]
    fake_batch["interrupt_at"], fake_batch["batches"] = None, []
    sweep = Sweep(CASE, members, 0.1, tmp_path, progress=False, batch="auto")
    assert sweep.run()["index"].tolist() == [0, 1, 2, 3] and sorted(sweep.ran) == [2, 3] and fake_batch["batches"] == [[2, 3]]


def test_a_summary_of_another_duration_is_not_adopted(fake_batch, tmp_path, monkeypatch):
    """A member's summary.json records the duration and hold time it was made with: with
    sweep.json removed, a sweep of another duration into the folder reruns its members instead of
    taking their old summaries."""
    fake_batch["bad"] = set()
    members = plan(CASE, 2, {"jitter_yaw": [5.0]})
    Sweep(CASE, members, 0.1, tmp_path, progress=False, batch=2).run()
    with open(tmp_path / "members/m0000/summary.json") as f:
        assert {k: v for k, v in json.load(f).items() if k in ("duration", "hold_time")} == {"duration": 0.1, "hold_time": 1.0}
    os.remove(tmp_path / "sweep.json")
    sweep = Sweep(CASE, members, 0.2, tmp_path, progress=False, batch=2)
    sweep.run()
    assert sorted(sweep.ran) == [0, 1]


def test_sweep_refuses_repeated_members_and_warns_of_a_hold_longer_than_the_run(tmp_path):
    """The same (seed, parameters) twice would be one run counted as two trials (refused); a hold
    time longer than the run can never be met, so every P would be 0 (a warning: a short trial
    sweep may mean it)."""
    a = plan(CASE, 2, {"jitter_yaw": [5.0]})
    again = [Member(2, a[1].seed, dict(a[1].params))]
    with pytest.raises(ConfigError, match=r"members: m0002 \(seed=1, jitter_yaw=5.0\) repeats m0001"):
        Sweep(CASE, a + again, 0.1, tmp_path)
    with pytest.warns(UserWarning, match=r"hold_time = 2.0 s is longer than duration = 1.5 s: no member can meet the blocking rule"):
        Sweep(CASE, a, 1.5, tmp_path, hold_time=2.0)
    assert not os.listdir(tmp_path)


def test_a_member_that_blocked_before_its_trip_counts_as_blocked():
    """Probabilities count a tripped member whose blocking rule was met before the trip as a
    blocked trial (its outcome is known); only the tripped members that had not blocked are left
    out, with a warning. 8 members ran to the end (1 blocked), 2 blocked and then tripped, 1
    tripped unblocked: P = 3 / 10, Wilson interval of (3, 10)."""
    status = ["ok"] * 8 + ["tripped"] * 3
    blocked = [True] + [False] * 7 + [True, True, False]
    tab = {"status": np.array(status), "blocked": np.array(blocked), "backwater_rise": np.array([0.1] * 8 + [0.5, 0.6, 0.7])}
    with pytest.warns(UserWarning, match="1 member\\(s\\) tripped the guard before any blocking"):
        (row,) = probabilities(tab, by=[])
    lo, hi = wilson_interval(3, 10)
    assert (row["n"], row["blocked"], row["tripped"]) == (10, 3, 1)
    assert row["probability"] == pytest.approx(0.3) and (row["lo"], row["hi"]) == pytest.approx((lo, hi))
    assert row["rise_max"] == pytest.approx(0.1), "the rise over the members that ran to the end"
