"""Window means of the hydrostatic probes (relative to rho g h) and the drift between the last two
windows, from run files of `warpmps run hydrostatic --device cpu [--set courant_sound=0.19]
[--set probe_kernel=mps]` (2026-12-17, CPU, warp 1.19.0)."""
import sys
import h5py
import numpy as np

for path in sys.argv[1:]:
    with h5py.File(path) as f:
        t, p = f["series/time"][:], f["series/probe_pressure"][:]
        a = f["series/probe_pressure"].attrs
        ref = 1000 * 9.81 * np.asarray(a["depths"])
        weight = a["weight"] if "weight" in a else "MPS weight (eq. 7) within r_e"
    means = {}
    for lo, hi in ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0)):
        m = (t > lo + 1e-9) & (t <= hi + 1e-9)
        means[(lo, hi)] = p[m].mean(0)
    drift = np.abs(means[(1.5, 2.0)] - means[(1.0, 1.5)]) / ref
    print(path, f"({weight}):", " | ".join(f"{lo}-{hi} s: " + " / ".join(f"{100 * (v / r - 1):+.1f} %" for v, r in zip(mv, ref))
                                           for (lo, hi), mv in means.items()),
          "| drift:", " / ".join(f"{100 * v:.2f} %" for v in drift))
