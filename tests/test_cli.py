"""Command line and input validation: bad input fails before any work, naming the parameter."""

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

import warpmps
from warpmps.config import ConfigError


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "warpmps", *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def test_cases_lists_one_line_each():
    r = run_cli("cases")
    assert r.returncode == 0
    table = r.stdout.split("\n\n")[0]  # then a hint: warpmps cases CASE lists the parameters
    lines = [l for l in table.splitlines() if l.strip()]
    assert [l.split()[0] for l in lines] == warpmps.case_names()
    assert "(default)" in lines[warpmps.case_names().index(warpmps.scenes.DEFAULT_CASE)]


@pytest.mark.parametrize(
    "args, words",
    [
        (["run", "dam_break", "--d0", "-0.01"], ["d0", "allowed"]),
        (["run", "dam_break", "--d0", "0"], ["d0", "allowed"]),
        (["run", "no_such_case"], ["case", "no_such_case", "hydrostatic"]),
        (["run", "hydrostatic", "--set", "no_such_key=1"], ["no_such_key", "allowed keys"]),
        (["run", "hydrostatic", "--set", "beta=1.5"], ["beta", "(0, 1)"]),
        (["run", "hydrostatic", "--set", "beta=0"], ["beta", "(0, 1)"]),
        (["run", "hydrostatic", "--set", "dt_mode=fixed", "--set", "dt=0.01"], ["dt", "stability bound", "allowed"]),
        (["run", "hydrostatic", "--set", "pressure_gradient=upwind"], ["pressure_gradient", "standard"]),
        (["run", "hydrostatic", "--duration", "-1"], ["duration", "allowed"]),
    ],
)
def test_bad_input_fails_before_work(tmp_path, args, words):
    out = tmp_path / "out"
    r = run_cli(*args, "--out", str(out), "--quiet")
    assert r.returncode != 0
    for w in words:
        assert w in r.stderr, r.stderr
    # nothing half-written: no run file, and no output directory content
    assert not out.exists() or not any(out.iterdir())


def test_unwritable_output_directory(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    r = run_cli("run", "hydrostatic", "--out", str(blocker / "sub"), "--quiet")
    assert r.returncode != 0
    assert "--out" in r.stderr and "writable" in r.stderr


def test_api_rejects_bad_values():
    with pytest.raises(ConfigError, match=r"beta = 1.2 is out of range: allowed \(0, 1\)"):
        warpmps.make_case("hydrostatic", beta=1.2)
    with pytest.raises(ConfigError, match="d0"):
        warpmps.make_case("dam_break", d0=-1.0)
    with pytest.raises(ConfigError, match="unknown parameter"):
        warpmps.make_case("dam_break", colum_width=0.1)


def test_run_writes_hdf5(tmp_path):
    """A short hydrostatic run through the CLI writes the documented file layout."""
    r = run_cli("run", "hydrostatic", "--out", str(tmp_path), "--duration", "0.01", "--d0", "0.025", "--quiet")
    assert r.returncode == 0, r.stderr
    path = tmp_path / "hydrostatic.h5"
    with h5py.File(path) as f:
        for key in ("config", "warpmps_version", "warp_version", "device", "d0", "particles", "steps", "wall_time_s"):
            assert key in f.attrs, key
        assert f.attrs["d0"] == pytest.approx(0.025)
        assert f.attrs["steps"] > 0
        t = f["series/time"][:]
        assert t[-1] == pytest.approx(0.01, rel=1e-6)
        pp = f["series/probe_pressure"]
        assert pp.shape == (len(t), 2) and pp.attrs["units"] == "Pa"
        assert np.allclose(pp.attrs["depths"], (0.1, 0.15))
        for name in f["series"]:
            assert "units" in f["series"][name].attrs
            assert np.all(np.isfinite(f["series"][name][:]))
    assert not [p for p in os.listdir(tmp_path) if ".tmp-" in p]
