"""Reliability (issue 17): two runs and one folder, stale files, restart beside its file,
interrupts, sizes refused before allocation, duplicated keys, export-usd's errors. Each test
reproduces the reported failure and asserts the new behaviour (exit codes: docs/reliability.md)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import tracemalloc

import h5py
import numpy as np
import pytest

import warpmps
from warpmps import cli
from warpmps.io.frames import frames_run_id

CASE = "dam_break_small"


def warpmps_cmd(*args):
    return [sys.executable, "-m", "warpmps", *args]


def run_cli(*args, cwd=None, timeout=600):
    return subprocess.run(warpmps_cmd(*args), capture_output=True, text=True, cwd=cwd, timeout=timeout)


def error_line(r):
    """The one line a failure ends with; no traceback for a user error."""
    assert "Traceback" not in r.stderr, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert lines and lines[-1].startswith("warpmps: error: "), r.stderr
    return lines[-1]


def checkpoint_of(path):
    with h5py.File(path, "r") as f:
        g = f["checkpoint"]
        return {k: g[k][...] for k in ("particle_x", "particle_v", "particle_id")}, {k: f[f"series/{k}"][...] for k in f["series"]}, dict(f.attrs)


def wait_for(cond, timeout=120.0, what="a condition"):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def solo(tmp_path_factory):
    """One uninterrupted, unshared run (0.1 s, no USD) that the concurrent and interrupted runs
    are compared with: CPU runs are deterministic, so their final files must be bit-identical."""
    out = tmp_path_factory.mktemp("solo")
    r = run_cli("run", CASE, "--duration", "0.1", "--no-usd", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out / f"{CASE}.h5"


def test_second_run_into_a_busy_folder_refuses_and_the_first_is_intact(tmp_path, solo):
    out = tmp_path / "out"
    first = subprocess.Popen(warpmps_cmd("run", CASE, "--duration", "0.1", "--no-usd", "--quiet", "--out", str(out)),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: (out / ".warpmps.lock").exists(), what="the first run's lock")
        t0 = time.time()
        second = run_cli("run", CASE, "--duration", "0.1", "--no-usd", "--quiet", "--out", str(out))
        assert second.returncode == cli.EXIT_BUSY
        line = error_line(second)
        assert f"PID {first.pid}" in line and socket.gethostname() in line and "in use" in line
        assert time.time() - t0 < 60  # refused before building anything (no run of its own)
        _, err = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, err
    assert not (out / ".warpmps.lock").exists()  # released at the end
    got, series, _ = checkpoint_of(out / f"{CASE}.h5")
    want, want_series, _ = checkpoint_of(solo)
    for k in want:
        assert np.array_equal(got[k], want[k]), k
    for k in want_series:
        assert np.array_equal(series[k], want_series[k]), k


def test_stale_lock_is_replaced_and_reported(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # a PID of this host that no longer runs
    (out / ".warpmps.lock").write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(), "case": "old", "started": "then"}))
    r = run_cli("run", CASE, "--duration", "0.005", "--no-usd", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert f"stale lock of run 'old' (PID {dead.pid}" in r.stderr
    assert not (out / ".warpmps.lock").exists()
    # a lock from another host cannot be checked from here: refused, naming it
    (out / ".warpmps.lock").write_text(json.dumps({"pid": 1, "host": "elsewhere.example", "case": "far", "started": "then"}))
    r = run_cli("run", CASE, "--duration", "0.005", "--no-usd", "--out", str(out))
    assert r.returncode == cli.EXIT_BUSY and "elsewhere.example" in error_line(r)


def test_api_recorder_takes_the_lock(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    busy = warpmps.recorder.OutputLock(out, "other")
    with busy:
        sim = warpmps.Simulation(CASE, device="cpu")
        with pytest.raises(warpmps.ConfigError, match="in use by run 'other'"):
            sim.run(0.005, outputs=warpmps.Recorder(out, usd=False))
    sim.run(0.005, outputs=warpmps.Recorder(out, usd=False))  # free again
    assert (out / f"{CASE}.h5").exists() and not (out / ".warpmps.lock").exists()


def test_stale_files_of_an_earlier_run_are_replaced_not_mixed(tmp_path):
    out = tmp_path / "out"
    r = run_cli("run", CASE, "--duration", "0.01", "--frames", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / f"{CASE}.frames.h5").exists()
    r = run_cli("run", CASE, "--duration", "0.005", "--no-usd", "--out", str(out))  # no --frames, no USD this time
    assert r.returncode == 0, r.stderr
    assert "replaced the files of an earlier" in r.stderr
    assert not (out / f"{CASE}.frames.h5").exists() and not (out / f"{CASE}.usdc").exists() and not (out / f"{CASE}.usd_frames").exists()
    e = run_cli("export-usd", str(out / f"{CASE}.h5"))
    assert e.returncode == cli.EXIT_INPUT and "no particle frames" in error_line(e)


def test_export_usd_refuses_frames_of_another_run(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for out, dur in ((a, "0.01"), (b, "0.0075")):
        r = run_cli("run", CASE, "--duration", dur, "--frames", "--no-usd", "--quiet", "--out", str(out))
        assert r.returncode == 0, r.stderr
    shutil.copy(b / f"{CASE}.frames.h5", a / f"{CASE}.frames.h5")  # a stale frames file from another run
    e = run_cli("export-usd", str(a / f"{CASE}.h5"))
    assert e.returncode == cli.EXIT_INPUT
    line = error_line(e)
    assert "another run" in line and f"{CASE}.frames.h5" in line
    ok = run_cli("export-usd", str(b / f"{CASE}.h5"))  # its own frames: exported
    assert ok.returncode == 0, ok.stderr
    assert (b / f"{CASE}.usdc").exists()
    # export-vtk and plot refuse the stale frames too (they used to write them as the run's); in
    # process, as the same commands' other tests run them
    for cmd, out in (("export-vtk", a / "x.vtkhdf"), ("plot", a / "x.png")):
        assert cli.main([cmd, str(a / f"{CASE}.h5"), "--out", str(out)]) == cli.EXIT_INPUT
        assert "another run" in capsys.readouterr().err and not out.exists()
    # a frames file cut short (a copy that did not finish) is refused at once: HDF5's SWMR reader
    # used to retry its metadata reads with growing waits, so export-vtk hung
    data = (b / f"{CASE}.frames.h5").read_bytes()
    (a / f"{CASE}.frames.h5").write_bytes(data[: len(data) // 2])
    with h5py.File(a / f"{CASE}.h5", "a") as f:
        f.attrs["run_id"] = frames_run_id(b / f"{CASE}.frames.h5")  # so that only the cut is wrong
    for cmd, out in (("export-vtk", a / "x.vtkhdf"), ("plot", a / "x.png"), ("export-usd", a / "x.usdc")):
        t0 = time.perf_counter()
        assert cli.main([cmd, str(a / f"{CASE}.h5"), "--out", str(out)]) == cli.EXIT_INPUT
        assert time.perf_counter() - t0 < 30.0  # a refusal, not the retry loop (minutes): generous for a loaded CI machine
        assert "is cut short" in capsys.readouterr().err and not out.exists()


def test_restart_continues_beside_its_run_file(tmp_path):
    out, elsewhere = tmp_path / "run", tmp_path / "cwd"
    elsewhere.mkdir()
    r = run_cli("run", CASE, "--duration", "0.01", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("run", "--restart", str(out / f"{CASE}.h5"), "--duration", "0.02", "--quiet", cwd=elsewhere)
    assert r.returncode == 0, r.stderr
    assert not (elsewhere / "out").exists()  # nothing written to ./out
    with h5py.File(out / f"{CASE}.h5") as f:
        assert f.attrs["status"] == "completed" and f["series/time"][-1] == pytest.approx(0.02)
    assert str(out / f"{CASE}.usdc") in r.stderr


def test_a_run_killed_before_its_first_checkpoint_leaves_a_run_file_to_restart_from(tmp_path):
    """SIGKILL (no handler runs: out of memory, a killed job, power) while the run is stepping and
    before its first checkpoint (--checkpoint-interval 100 s): the run file written when the run
    opened its files is there, at t = 0 and status "running", and a restart from it completes.
    Before, the earlier run's files had been removed and no run file existed until the first
    checkpoint: nothing to restart from."""
    out = tmp_path / "out"
    proc = subprocess.Popen(warpmps_cmd("run", CASE, "--duration", "0.1", "--no-usd", "--checkpoint-interval", "100", "--out", str(out)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        seen, t0 = b"", time.time()
        while b" step " not in seen:  # stepping: its first progress line
            chunk = os.read(proc.stderr.fileno(), 4096)
            assert chunk, "the run ended before it was killed: " + seen.decode()
            seen += chunk
            assert time.time() - t0 < 120
        proc.kill()
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    run_file = out / f"{CASE}.h5"
    with h5py.File(run_file) as f:
        assert f.attrs["status"] == "running" and float(f["checkpoint"].attrs["time"]) == 0.0
    r = run_cli("run", "--restart", str(run_file), "--duration", "0.005", "--quiet")
    assert r.returncode == 0, r.stderr
    with h5py.File(run_file) as f:
        assert f.attrs["status"] == "completed" and float(f["checkpoint"].attrs["time"]) == pytest.approx(0.005)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, cli.EXIT_SIGINT), (signal.SIGTERM, cli.EXIT_SIGTERM)], ids=["SIGINT", "SIGTERM"])
def test_interrupt_checkpoints_and_restart_is_bit_identical(tmp_path, solo, sig, code):
    out = tmp_path / "out"
    proc = subprocess.Popen(warpmps_cmd("run", CASE, "--duration", "0.1", "--no-usd", "--out", str(out)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        # wait until it is stepping (its first progress line), reading the pipe as it comes
        seen = b""
        t0 = time.time()
        while b" step " not in seen:
            chunk = os.read(proc.stderr.fileno(), 4096)
            assert chunk, "the run ended before it was interrupted: " + seen.decode()
            seen += chunk
            assert time.time() - t0 < 120
        proc.send_signal(sig)
        _, rest = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = (seen + rest).decode()
    assert proc.returncode == code, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    restart_line = err.strip().splitlines()[-1].strip()
    assert restart_line == f"warpmps run --restart {out / (CASE + '.h5')} --duration 0.1"
    with h5py.File(out / f"{CASE}.h5") as f:
        assert f.attrs["status"] == "interrupted"
        t_stop = float(f["checkpoint"].attrs["time"])
    assert 0 < t_stop < 0.1
    if sig == signal.SIGTERM:
        return  # the restart's bit-identity is checked once, after SIGINT
    r = subprocess.run(warpmps_cmd(*restart_line.split()[1:], "--quiet"), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    got, series, attrs = checkpoint_of(out / f"{CASE}.h5")
    want, want_series, _ = checkpoint_of(solo)
    assert attrs["status"] == "completed"
    for k in want:
        assert np.array_equal(got[k], want[k]), k
    for k in want_series:
        assert np.array_equal(series[k], want_series[k]), k


def test_a_run_of_days_says_so_and_stops_cleanly(tmp_path):
    """sound_speed = 1e5 m/s makes dt 2e-8 s: the estimate is printed even with --quiet (more than
    an hour), and Ctrl-C then stops it with the restart line."""
    proc = subprocess.Popen(warpmps_cmd("run", CASE, "--set", "sound_speed=1e5", "--quiet", "--no-usd", "--out", str(tmp_path)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        t0 = time.time()
        while "estimate" not in line:
            line = proc.stderr.readline()
            assert line or proc.poll() is None, "the run ended without an estimate"
            assert time.time() - t0 < 120
        assert "more steps" in line and ("h of wall time" in line or "days of wall time" in line)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == cli.EXIT_SIGINT and "warpmps run --restart" in err


def test_too_fine_d0_is_refused_before_allocating(tmp_path):
    """--d0 1e-9 used to fail after 25 s in NumPy ("Unable to allocate 568 PiB"): the lattice is
    counted before it is built, and the message gives a d0 that fits. The module is imported
    first: its import (2 s, 6 s under tracemalloc, when this test is the first of its worker to
    use it) defines the kernels and is not the work whose refusal is timed."""
    import warpmps.simulation  # noqa: F401

    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(warpmps.ConfigError, match=r"d0 = 1e-09 m is too fine.*a d0 that fits is about") as e:
            warpmps.Simulation("dam_break", device="cpu", d0=1e-9)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    elapsed = time.perf_counter() - t0
    assert peak < 50e6, peak  # no large allocation was attempted (tracemalloc sees NumPy's)
    assert elapsed < 5.0  # the bound: refused at once, not after building
    largest = float(str(e.value).rsplit("about", 1)[1].split()[0])
    assert 1e-5 < largest < 0.005  # a d0 that fits this machine, finer than the case's own
    r = run_cli("run", "dam_break", "--d0", "1e-9", "--out", str(tmp_path))
    assert r.returncode == cli.EXIT_INPUT and "too fine" in error_line(r)


@pytest.mark.parametrize("args, words", [
    (["--set", "beta=2", "--set", "beta=0.9"], ["beta", "twice", "beta=2", "beta=0.9"]),
    (["--d0", "0.02", "--set", "d0=0.03"], ["--d0 0.02", "--set d0=0.03", "once"]),
    (["--duration", "0.1", "--set", "duration=0.2"], ["--duration 0.1", "--set duration=0.2"]),
], ids=["set-twice", "d0-twice", "duration-twice"])
def test_duplicated_keys_are_refused(tmp_path, args, words):
    r = run_cli("run", CASE, *args, "--out", str(tmp_path / "o"))
    assert r.returncode == cli.EXIT_INPUT
    line = error_line(r)
    for w in words:
        assert w in line, line
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def frames_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("frames_run")
    r = run_cli("run", CASE, "--duration", "0.01", "--frames", "--no-usd", "--quiet", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def _corrupt(src, dst, at=0.5, n=4096):
    data = bytearray(src.read_bytes())
    i = int(len(data) * at)
    data[i:i + n] = bytes((b ^ 0xFF) for b in data[i:i + n])
    dst.write_bytes(bytes(data))


def test_export_usd_errors_are_one_line(tmp_path, frames_run):
    run_file, frames = frames_run / f"{CASE}.h5", frames_run / f"{CASE}.frames.h5"
    # a corrupt frames file
    d = tmp_path / "corrupt_frames"
    d.mkdir()
    shutil.copy(run_file, d / run_file.name)
    (d / frames.name).write_bytes(b"not an HDF5 file" * 100)
    r = run_cli("export-usd", str(d / run_file.name))
    assert r.returncode == cli.EXIT_INPUT and f"cannot read the frames file {d / frames.name}" in error_line(r)
    # a destination that cannot be written (its folder is a file)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    r = run_cli("export-usd", str(run_file), "--out", str(blocker / "x.usdc"))
    assert r.returncode == cli.EXIT_IO and f"cannot write {blocker / 'x.usdc'}" in error_line(r)
    # a bit-flipped run file is refused naming it
    d = tmp_path / "flipped"
    d.mkdir()
    _corrupt(run_file, d / run_file.name, at=0.0, n=64)
    shutil.copy(frames, d / frames.name)
    r = run_cli("export-usd", str(d / run_file.name))
    assert r.returncode == cli.EXIT_INPUT and str(d / run_file.name) in error_line(r)
    # a frames file given where a run file is expected
    r = run_cli("export-usd", str(frames))
    assert r.returncode == cli.EXIT_INPUT and "frames file, not a run file" in error_line(r)


def test_export_usd_refuses_a_frame_rate_that_merges_frames(tmp_path):
    """A frame rate that puts two frames on one frame number is refused before anything is
    written. Before, a traceback came after the stage there had been replaced by a one-frame
    stage. Frames every 0.02 s (the run's USD rate, 50 fps): --fps 10 merges them, --fps 50 does not."""
    r = run_cli("run", CASE, "--duration", "0.04", "--frames", "--no-usd", "--quiet", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    stage = tmp_path / f"{CASE}.usdc"
    stage.write_bytes(b"the run's own stage")
    r = run_cli("export-usd", str(tmp_path / f"{CASE}.h5"), "--fps", "10")
    assert r.returncode == cli.EXIT_INPUT and "--fps = 10 puts the frames at t = 0 s and t = 0.02 s on the same frame" in error_line(r)
    assert "allowed --fps >= 50 (the frames are 0.02 s apart)" in error_line(r)
    assert stage.read_bytes() == b"the run's own stage" and not (tmp_path / "usd_frames").exists()
    r = run_cli("export-usd", str(tmp_path / f"{CASE}.h5"), "--fps", "50")
    assert r.returncode == 0 and "wrote 3 frames" in r.stderr, r.stderr


def test_restart_from_a_frames_file_says_not_a_run_file(tmp_path, frames_run):
    frames = frames_run / f"{CASE}.frames.h5"
    r = run_cli("run", "--restart", str(frames), "--out", str(tmp_path))
    assert r.returncode == cli.EXIT_INPUT
    line = error_line(r)
    assert "not a warpmps run file" in line and "frames file" in line
    flipped = tmp_path / "flipped.h5"
    _corrupt(frames_run / f"{CASE}.h5", flipped, at=0.0, n=64)
    r = run_cli("run", "--restart", str(flipped), "--out", str(tmp_path))
    assert r.returncode == cli.EXIT_INPUT and str(flipped) in error_line(r)


def test_scene_too_large_for_the_device_is_refused_before_allocation(monkeypatch):
    """With 50 MB free on the device, the dam break at a/d0 = 20 (30,080 particles, about 14 MB of
    particle arrays at 500 B each with the 64-slot neighbour list) fits; at a/d0 = 40 (about
    200,000 particles, 96 MB) it does not; the refusal gives the estimate and a d0 that fits, and
    the cases built at that d0 do fit (a 2D slab, its 3D form, the default case)."""
    from warpmps import memory

    monkeypatch.setattr(memory, "device_available", lambda device: 50_000_000)
    sim = warpmps.Simulation("dam_break", device="cpu")
    assert sim.memory_estimate == pytest.approx(sim.model.capacity * memory.device_bytes_per_particle(64))
    with pytest.raises(warpmps.ConfigError, match=r"d0 = 0.0025 m is too fine for cpu: .* particle slots need about .* MB and 42.5 MB can "
                       r"be used; a d0 that fits is about"):
        warpmps.Simulation("dam_break", device="cpu", d0=0.0025)
    monkeypatch.setattr(memory, "device_available", lambda device: 20_000_000)
    for case, d0 in (("dam_break_small", 0.001), ("dam_break", 0.002), ("dam_break_3d", 0.004)):
        with pytest.raises(warpmps.ConfigError, match="too fine") as e:
            warpmps.Simulation(case, device="cpu", d0=d0)
        suggested = float(str(e.value).rsplit("about", 1)[1].split()[0])
        fits = warpmps.Simulation(case, device="cpu", d0=suggested)  # following the advice works
        assert fits.memory_estimate <= memory.USABLE_FRACTION * 20_000_000


def test_extreme_d0_is_a_clear_error_not_an_overflow(tmp_path):
    for d0 in ("1e-200", "1e-320"):
        r = run_cli("run", CASE, "--d0", d0, "--out", str(tmp_path))
        assert r.returncode == cli.EXIT_INPUT and "d0" in error_line(r) and "1e-12" in error_line(r)


def test_restart_into_a_folder_of_another_run_replaces_its_files(tmp_path):
    """--restart A/CASE.h5 --out B, where B holds an unrelated run of the same case with frames:
    B's files are replaced, not adopted (the restarted run keeps its own run id)."""
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_cli("run", CASE, "--duration", "0.01", "--no-usd", "--quiet", "--out", str(a)).returncode == 0
    assert run_cli("run", CASE, "--duration", "0.02", "--d0", "0.0125", "--frames", "--quiet", "--out", str(b)).returncode == 0
    with h5py.File(a / f"{CASE}.h5") as f:
        rid = f.attrs["run_id"]
    r = run_cli("run", "--restart", str(a / f"{CASE}.h5"), "--duration", "0.02", "--out", str(b))
    assert r.returncode == 0, r.stderr
    assert "replaced the files of an earlier" in r.stderr
    with h5py.File(b / f"{CASE}.h5") as f:
        assert f.attrs["run_id"] == rid and f["checkpoint"].attrs["time"] == pytest.approx(0.02)
    assert not (b / f"{CASE}.frames.h5").exists()  # the other run's frames are gone
    assert not (b / f"{CASE}.usdc").exists()  # and its stage: the restarted run had no USD


def test_empty_lock_file_is_taken_and_export_usd_respects_a_held_lock(tmp_path, frames_run):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".warpmps.lock").write_text("")  # a run killed between creating and writing its lock
    assert run_cli("run", CASE, "--duration", "0.005", "--no-usd", "--quiet", "--out", str(out)).returncode == 0
    with warpmps.recorder.OutputLock(out, "a running run"):
        r = run_cli("export-usd", str(frames_run / f"{CASE}.h5"), "--out", str(out / "x.usdc"))
        assert r.returncode == cli.EXIT_BUSY and "a running run" in error_line(r)
    assert not (out / "x.usdc").exists()


def test_recorder_and_run_flags_are_bools_and_numbers_may_be_numpy():
    with pytest.raises(warpmps.ConfigError, match="usd = 'no' must be True or False"):
        warpmps.Recorder("out", usd="no")
    with pytest.raises(warpmps.ConfigError, match="frames = 'false'"):
        warpmps.Recorder("out", frames="false")
    rec = warpmps.Recorder("out", fps=np.int64(50), checkpoint_interval=np.float32(0.01))
    assert rec.fps == 50.0 and type(rec.fps) is float and rec.checkpoint_interval == pytest.approx(0.01)
    sim = warpmps.Simulation(CASE, device="cpu")
    with pytest.raises(warpmps.ConfigError, match="progress = 'yes' must be True or False"):
        sim.run(0.0025, progress="yes")
    sim.run(np.float32(0.0025))
    assert sim.time == 0.0025  # float32 0.0025 taken as 0.0025, an output time (not 0.00249999994)


def test_restart_of_a_run_with_frames_keeps_writing_them(tmp_path):
    """A restart without --frames of a run that wrote frames used to leave the frames file cut at
    the checkpoint; the run file remembers the option."""
    r = run_cli("run", CASE, "--duration", "0.01", "--frames", "--no-usd", "--quiet", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    r = run_cli("run", "--restart", str(tmp_path / f"{CASE}.h5"), "--duration", "0.02", "--quiet")
    assert r.returncode == 0, r.stderr
    from warpmps.io.frames import frames_run_id, read_frames

    times = [t for t, *_ in read_frames(str(tmp_path / f"{CASE}.frames.h5"))]
    assert times[-1] == pytest.approx(0.02) and np.all(np.diff(times) > 0)
    with h5py.File(tmp_path / f"{CASE}.h5") as f:
        assert frames_run_id(str(tmp_path / f"{CASE}.frames.h5")) == f.attrs["run_id"]
    assert not (tmp_path / f"{CASE}.usdc").exists()  # --no-usd is kept too
