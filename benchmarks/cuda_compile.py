"""CUDA compilation of a case's kernels, ahead of time, on a machine without a GPU.

Warp's wheel carries NVRTC, so the CUDA code of every kernel module can be generated and compiled
for a GPU architecture (``--arch 90``: H100 and H200) here, with no driver. This script builds the
case on the CPU (which loads the Python modules its step, diagnostics and compaction use), then
compiles each of their Warp modules for ``--arch`` into an empty folder with
``wp.compile_aot_module``, one after another and then ``--workers`` at a time, and writes the
time of each. It shows that the CUDA code compiles (a failure names the module) and what the
NVRTC part of a cold start on the GPU machine costs, per module, before that machine is found.

    python benchmarks/cuda_compile.py --case bridge --arch 90 --json out/cuda_compile.json
    python benchmarks/cuda_compile.py --all    # every kernel module of the package, not one case's

It needs ``warpmps.runtime.warp_modules`` and ``loaded_modules`` (2026-12-18 on).
"""

import argparse
import concurrent.futures
import datetime
import importlib
import json
import os
import pkgutil
import sys
import tempfile
import time


def python_modules(case, all_modules):
    """The Python modules holding the kernels a CPU build of ``case`` loaded (or, with
    all_modules, every module of warpmps.kernels)."""
    from warpmps import runtime

    if all_modules:
        import warpmps.kernels as kernels

        return [importlib.import_module(f"warpmps.kernels.{m.name}") for m in pkgutil.iter_modules(kernels.__path__)]
    import warpmps

    warpmps.Simulation(case, device="cpu")
    return [sys.modules[n] for n in runtime.loaded_modules("cpu")]  # what the build loaded


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="bridge")
    ap.add_argument("--all", action="store_true", help="every kernel module of the package instead of one case's")
    ap.add_argument("--arch", type=int, default=90, help="GPU architecture (90: H100/H200)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="modules compiled at a time in the second pass")
    ap.add_argument("--label", default="")
    ap.add_argument("--json", default=None, help="append one JSON row")
    args = ap.parse_args(argv)
    if args.arch < 50 or args.workers < 1:
        ap.error(f"--arch = {args.arch} (allowed >= 50) / --workers = {args.workers} (allowed >= 1)")

    from warpmps import runtime

    wp = runtime.init()
    mods = [(m.name, m) for m in runtime.warp_modules(python_modules(args.case, args.all))]
    rows, failed = [], []
    with tempfile.TemporaryDirectory(prefix="warpmps_aot_") as tmp:
        t_all = time.perf_counter()
        for name, m in mods:  # one after another: each module's own time
            t = time.perf_counter()
            try:
                wp.compile_aot_module(m, arch=args.arch, module_dir=os.path.join(tmp, "seq"))
            except Exception as e:  # a module whose CUDA code does not compile: named, and the others go on
                failed.append({"module": name, "error": f"{type(e).__name__}: {e}"[:2000]})
                continue
            rows.append({"module": name, "seconds": time.perf_counter() - t})
        sequential = time.perf_counter() - t_all

        def one(item):
            wp.compile_aot_module(item[1], arch=args.arch, module_dir=os.path.join(tmp, "par"))

        ok = [item for item in mods if item[0] not in {f["module"] for f in failed}]
        t = time.perf_counter()
        with concurrent.futures.ThreadPoolExecutor(max_workers=args.workers) as ex:
            list(ex.map(one, ok))
        parallel = time.perf_counter() - t
    out = {"label": args.label, "case": "all" if args.all else args.case, "arch": args.arch, "warp": wp.config.version,
           "date": datetime.date.today().isoformat(), "cpu_count": os.cpu_count(), "modules": len(mods),
           "sequential_s": sequential, "parallel_s": parallel, "workers": args.workers, "failed": failed,
           "per_module": sorted(rows, key=lambda r: -r["seconds"])}
    print(json.dumps(out))
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "a") as f:
            f.write(json.dumps(out) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
