"""A peer side by side (issue 22): PySPH's 3D dam break and warpmps' dam-break block, timed alike.

    python benchmarks/peer_pysph.py --engine both --fluid 20000 60000 --steps 100 --json peer.json
    /work/pysphenv/bin/python benchmarks/peer_pysph.py --engine pysph --fluid 20000 --threads 2
    python benchmarks/peer_pysph.py --engine warpmps --fluid 20000 --device cpu
    python benchmarks/peer_pysph.py --engine pysph --backend opencl --fluid 250000   # on a GPU machine

PySPH is not a dependency of warpmps: it lives in its own virtualenv (``--pysph-python``, by default
/work/pysphenv/bin/python). ``--engine both`` runs each engine in a subprocess with its own
interpreter (warpmps with ``--warpmps-python``, by default the one running this script), warpmps
first, and then PySPH at the spacing whose fluid count is nearest warpmps' actual fluid count.

PySPH's case is its own example, ``pysph.examples.dam_break_3d`` (the SPHERIC test 2 tank,
3.22 x 1 x 1 m with the 1.228 x 1 x 0.55 m column and the obstacle; WCSPH, Wendland quintic with
h = 1.3 dx, EPEC integrator, adaptive step with the example's first 50 steps damped), driven
through its Application with ``--dx`` chosen so that the fluid count matches the target (or given
with ``--dx``). warpmps' case is ``benchmarks/throughput.py``'s ``build()``: dam_break_3d scaled to
the fluid count. The two cases are not the same flow (tank, column shape, wall treatment and
method differ); what is compared is the cost of a step and of a simulated second at the same fluid
count.

Both are timed the same way: setup and compilation happen before, then ``--warmup`` steps that are
not timed (60 by default: past PySPH's 50 damped steps; a CUDA warpmps run takes at least 73, for
its graph capture), then ``--steps`` steps between two synchronised wall-clock reads. PySPH is timed
inside its own solver loop (a pre-step callback at step ``warmup`` and at step ``warmup + steps``),
so its output writing and the end of ``solve()`` are outside the window; warpmps is timed around
``sim.solver.simulate(steps)``.

Each row: engine, version, backend and threads, fluid and total particles (fluid + walls; PySPH's
boundary and obstacle, warpmps' wall and dummy), steps, wall seconds, particle-steps/s with the
fluid alone and with all particles, the mean step dt (simulated time / steps), the sound speed c,
the spacing dx, dt c / dx, simulated seconds per wall second, and (since the two cases differ in
size, so that their simulated seconds do not compare) fluid particle-steps/s x dt c / dx: fluid
particles times simulated time in units of dx / c, per wall second. PySPH's CPU backend is
``openmp`` (its Cython code with OpenMP, ``--threads`` = OMP_NUM_THREADS, 2 by default) or
``cython`` (one thread); ``opencl`` and ``cuda`` need pyopencl / pycuda and a GPU. warpmps' CPU
kernels (Warp's CPU backend) run on one thread.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PYSPH_PYTHON = "/work/pysphenv/bin/python"


def finish(row):
    """The scale-free time to solution: fluid particles times simulated time in units of dx / c, per wall
    second (= fluid particle-steps/s x dt c / dx). The two cases differ in size (and so in dx and c), so
    their simulated seconds per wall second do not compare; this does."""
    row["fluid_acoustic_units_per_s"] = row["particle_steps_per_s_fluid"] * row["dt_c_over_dx"]
    return row


# ----------------------------------------------------------------------------------------- PySPH
def pysph_fluid_count(dx, nboundary_layers=1):
    """The fluid count of PySPH's DamBreak3DGeometry at spacing dx (its grid and tests, per axis)."""
    import numpy as np
    L, W, H = 3.22, 1.0, 0.55  # container length, width; column height
    fl = 1.228                 # column length
    g = nboundary_layers * dx
    eps = 0.1 * dx
    cw2 = 0.5 * W
    xs = np.mgrid[-g:L + g + eps:dx]
    ys = np.mgrid[-cw2 - g:cw2 + g + eps:dx]
    zs = np.mgrid[-g:1.0 + g + eps:dx]
    return int(((xs > 0) & (xs <= fl)).sum() * ((ys > -cw2) & (ys < cw2)).sum() * ((zs > 0) & (zs <= H)).sum())


def pysph_spacing(n_fluid):
    """The spacing (4 significant digits) whose fluid count is nearest n_fluid."""
    import numpy as np
    dx0 = (1.228 * 1.0 * 0.55 / n_fluid) ** (1.0 / 3.0)
    best = None
    for dx in np.unique(np.round(dx0 * np.linspace(0.9, 1.1, 2001), 6)):
        err = abs(pysph_fluid_count(dx) - n_fluid)
        if best is None or err < best[0]:
            best = (err, float(dx))
    return best[1]


def _sync(backend):
    if backend == "opencl":
        from compyle.opencl import get_queue
        get_queue().finish()
    elif backend == "cuda":
        import pycuda.driver as drv
        drv.Context.synchronize()


def run_pysph(args, n_fluid):
    if args.backend in ("openmp", "cython"):
        os.environ["OMP_NUM_THREADS"] = str(args.threads if args.backend == "openmp" else 1)
    elif args.backend == "opencl":
        try:
            import pyopencl
            pyopencl.get_platforms()
        except ImportError as e:
            sys.exit(f"--backend opencl needs pyopencl ({e}); pip install pyopencl, and an OpenCL ICD for the GPU "
                     "(NVIDIA: libnvidia-opencl.so.1 named in /etc/OpenCL/vendors/nvidia.icd or in OCL_ICD_VENDORS)")
        except Exception as e:  # no platform: the loader found no ICD
            sys.exit(f"--backend opencl: pyopencl finds no OpenCL platform ({type(e).__name__}: {e}); an NVIDIA "
                     "ICD is a file holding 'libnvidia-opencl.so.1' in /etc/OpenCL/vendors/ or in the folder named "
                     "by OCL_ICD_VENDORS")
    elif args.backend == "cuda":
        try:
            import pycuda  # noqa: F401
        except ImportError as e:
            sys.exit(f"--backend cuda needs pycuda ({e}) and nvcc on PATH (pycuda compiles its kernels with it)")
        if shutil.which("nvcc") is None:
            sys.exit("--backend cuda: pycuda compiles the generated kernels with nvcc, which is not on PATH")

    import numpy as np
    if sys.version_info >= (3, 12):
        import setuptools  # noqa: F401  (compyle imports distutils, which 3.12 has only as setuptools' copy)
    import compyle
    import pysph
    from compyle.config import get_config
    from pysph.examples import dam_break_3d as example

    card = "cpu"
    if args.backend == "opencl":  # a GPU device unless PYOPENCL_CTX picks one (the first platform may be a CPU's)
        import pyopencl as cl
        from compyle.opencl import get_context, set_context
        gpus = [d for p in cl.get_platforms() for d in p.get_devices() if d.type & cl.device_type.GPU]
        if gpus and "PYOPENCL_CTX" not in os.environ:
            set_context(cl.Context([gpus[0]]))
        card = get_context().devices[0].name
    elif args.backend == "cuda":
        import pycuda.autoinit  # noqa: F401  (what compyle uses)
        import pycuda.driver as drv
        card = drv.Context.get_device().name()

    dx = args.dx if args.dx else pysph_spacing(n_fluid)
    out = tempfile.mkdtemp(prefix="peer_pysph_")
    warmup, steps = args.warmup, args.steps
    argv = ["--dx", repr(dx), "--disable-output", "--pfreq", str(10 ** 9), "-q", "-d", out,
            "--tf", "100", "--max-steps", str(warmup + steps + 1)]
    argv += {"openmp": ["--openmp"], "cython": ["--no-openmp"], "opencl": ["--opencl"], "cuda": ["--cuda"]}[args.backend]
    if args.double:
        argv.append("--use-double")
    app = example.DamBreak3D(fname="dam_break_3d", output_dir=out)
    t0 = time.perf_counter()
    app.setup(argv)  # particles, equations, code generation and compilation
    setup_s = time.perf_counter() - t0
    solver = app.solver
    marks = {}

    def pre_step(s):
        if s.count in (warmup, warmup + steps):
            _sync(args.backend)
            marks[s.count] = (time.perf_counter(), s.t)

    solver.add_pre_step_callback(pre_step)
    t1 = time.perf_counter()
    solver.solve(show_progress=False)
    total_s = time.perf_counter() - t1
    shutil.rmtree(out, ignore_errors=True)
    (wa, ta), (wb, tb) = marks[warmup], marks[warmup + steps]
    el, simulated = wb - wa, tb - ta
    counts = {pa.name: int(pa.get_number_of_particles()) for pa in app.particles}
    nf, total = counts["fluid"], sum(counts.values())
    c, cfg = float(app.scheme.c0), get_config()
    threads = None
    if args.backend in ("openmp", "cython"):
        if cfg.use_openmp:
            from pysph.base.omp_threads import get_number_of_threads
            threads = int(get_number_of_threads())
        else:
            threads = 1
    dt = simulated / steps
    row = {"engine": "pysph", "version": pysph.__version__, "compyle": compyle.__version__, "numpy": np.__version__,
           "python": sys.version.split()[0], "backend": args.backend, "card": card, "openmp": bool(cfg.use_openmp), "threads": threads,
           "precision": "float64" if (args.backend in ("openmp", "cython") or cfg.use_double) else "float32",
           "case": "pysph.examples.dam_break_3d (SPHERIC test 2, with obstacle)", "method": "WCSPH, WendlandQuintic h=1.3dx, EPEC",
           "fluid": nf, "particles": total, "counts": counts, "dx": dx, "steps": steps, "warmup": warmup,
           "seconds": el, "ms_per_step": 1e3 * el / steps,
           "particle_steps_per_s_fluid": nf * steps / el, "particle_steps_per_s": total * steps / el,
           "dt_mean": dt, "c": c, "dt_c_over_dx": dt * c / dx, "simulated_s": simulated, "sim_s_per_wall_s": simulated / el,
           "setup_s": setup_s, "solve_s": total_s, "target_fluid": n_fluid}
    return finish(row)


# --------------------------------------------------------------------------------------- warpmps
def run_warpmps(args, n_fluid):
    import warp as wp
    wp.config.quiet = True
    import warpmps
    sys.path.insert(0, HERE)
    from throughput import build

    t0 = time.perf_counter()
    sim = build(n_fluid, args.device)
    dev = sim.device
    sim.solver.buffers.time_end.fill_(1e9)
    warmup = max(args.warmup, 73) if dev.is_cuda else args.warmup
    sim.solver.simulate(warmup)  # compile, capture the graphs, and the warm-up steps
    wp.synchronize_device(dev)
    setup_s = time.perf_counter() - t0
    step0, time0 = sim.steps, sim.time
    t1 = time.perf_counter()
    sim.solver.simulate(args.steps)
    wp.synchronize_device(dev)
    el = time.perf_counter() - t1
    sim.solver.check_guard()
    steps, simulated = sim.steps - step0, sim.time - time0
    m = sim.model
    counts = {}
    for k in ("fluid", "wall", "dummy"):
        try:
            counts[k] = int(m.kind_count(k))
        except Exception:
            pass
    nf, total = counts["fluid"], sim.particle_count
    c, d0 = float(m.sound_speed), float(m.d0)
    dt = simulated / steps
    row = {"engine": "warpmps", "version": warpmps.__version__, "warp": wp.config.version, "python": sys.version.split()[0],
           "backend": "warp-" + ("cuda" if dev.is_cuda else "cpu"), "device": str(dev),
           "card": dev.name if dev.is_cuda else "cpu", "threads": None if dev.is_cuda else 1, "precision": "float32",
           "case": "dam_break_3d block (benchmarks/throughput.py build())", "method": "explicit MPS",
           "fluid": nf, "particles": total, "counts": counts, "dx": d0, "steps": steps, "warmup": warmup,
           "seconds": el, "ms_per_step": 1e3 * el / steps,
           "particle_steps_per_s_fluid": nf * steps / el, "particle_steps_per_s": total * steps / el,
           "dt_mean": dt, "c": c, "dt_c_over_dx": dt * c / d0, "simulated_s": simulated, "sim_s_per_wall_s": simulated / el,
           "setup_s": setup_s, "target_fluid": n_fluid}
    return finish(row)


# ------------------------------------------------------------------------------------------ both
def child(python, engine, n_fluid, args, extra=()):
    cmd = [python, os.path.abspath(__file__), "--engine", engine, "--fluid", str(n_fluid), "--steps", str(args.steps),
           "--warmup", str(args.warmup), *extra]
    env = dict(os.environ)
    if engine == "pysph":
        cmd += ["--backend", args.backend, "--threads", str(args.threads)]
        if args.double:
            cmd.append("--double")
        env["OMP_NUM_THREADS"] = str(args.threads)
        env.pop("PYTHONPATH", None)
    else:
        cmd += ["--device", args.device]
    print("$ " + " ".join(cmd), file=sys.stderr, flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    lines = p.stdout.splitlines()
    rows = [json.loads(line) for line in lines if line.startswith("{")]
    sys.stderr.write("".join(line + "\n" for line in lines if not line.startswith("{")))  # the row is printed by main
    sys.stderr.flush()
    if p.returncode or not rows:
        raise SystemExit(f"{engine} run failed (exit {p.returncode})")
    return rows[-1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--engine", choices=["pysph", "warpmps", "both"], default="both")
    ap.add_argument("--fluid", type=int, nargs="+", default=[20_000, 60_000], help="target fluid particle counts")
    ap.add_argument("--dx", type=float, default=None, help="PySPH's spacing, instead of matching --fluid")
    ap.add_argument("--steps", type=int, default=100, help="timed steps")
    ap.add_argument("--warmup", type=int, default=60, help="untimed steps first (PySPH damps its first 50)")
    ap.add_argument("--backend", choices=["openmp", "cython", "opencl", "cuda"], default="openmp", help="PySPH's backend")
    ap.add_argument("--threads", type=int, default=2, help="OMP_NUM_THREADS for PySPH's openmp backend")
    ap.add_argument("--double", action="store_true", help="PySPH on a GPU in float64 (--use-double)")
    ap.add_argument("--device", default="cpu", help="warpmps' Warp device")
    ap.add_argument("--pysph-python", default=DEFAULT_PYSPH_PYTHON)
    ap.add_argument("--warpmps-python", default=sys.executable)
    ap.add_argument("--json", default=None, help="append the rows to this JSON file")
    args = ap.parse_args()

    rows = []
    for n in args.fluid:
        if args.engine == "pysph":
            rows.append(run_pysph(args, n))
        elif args.engine == "warpmps":
            rows.append(run_warpmps(args, n))
        else:
            w = child(args.warpmps_python, "warpmps", n, args)
            print(json.dumps(w), flush=True)
            rows.append(w)
            p = child(args.pysph_python, "pysph", w["fluid"], args,
                      extra=["--dx", repr(args.dx)] if args.dx else [])
            rows.append(p)
        print(json.dumps(rows[-1]), flush=True)
    if args.engine == "both":
        hdr = f"{'engine':8} {'backend':12} {'fluid':>7} {'total':>7} {'steps':>5} {'ms/step':>8} " \
              f"{'p-steps/s fluid':>15} {'p-steps/s all':>13} {'dt c/dx':>7} {'sim s/wall s':>12} {'fluid x dt c/dx /s':>18}"
        print(hdr, file=sys.stderr)
        for r in rows:
            be = r["backend"] + (f"x{r['threads']}" if r.get("threads") else "")
            print(f"{r['engine']:8} {be:12} {r['fluid']:7d} {r['particles']:7d} {r['steps']:5d} {r['ms_per_step']:8.1f} "
                  f"{r['particle_steps_per_s_fluid']:15.4g} {r['particle_steps_per_s']:13.4g} {r['dt_c_over_dx']:7.3f} "
                  f"{r['sim_s_per_wall_s']:12.4g} {r['fluid_acoustic_units_per_s']:18.4g}", file=sys.stderr)
    if args.json:  # appends to an existing file, so that several runs collect in one
        try:
            with open(args.json) as f:
                rows = json.load(f) + rows
        except (OSError, ValueError):
            pass
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
