"""Re-read the probes of a hydrostatic run from its frames with eq. 7, 2 d0, 3 d0 and 0.06 m sensors: sensor_sizes.py FRAMES d0 depth length."""
import h5py, numpy as np, sys
path = sys.argv[1]; d = float(sys.argv[2]); h = float(sys.argv[3]); L = float(sys.argv[4])
f = h5py.File(path)["frames"]
t = f["time"][:]; off = f["offset"][:]; kinds = f["kind"][:]
rg = 1000 * 9.81
def wendland(r, R):
    q = np.clip(r / R, 0, 1)
    return (1 - q) ** 4 * (1 + 4 * q)
deps = (0.1, 0.15)
res = {}
for k in range(len(t)):
    s = slice(off[k], off[k + 1]); x = f["position"][s]; p = f["pressure"][s]; fl = kinds[s] == 0
    x = x[fl]; p = p[fl]
    for dep in deps:
        r = np.linalg.norm(x - np.array([L / 2, L / 2, h - dep]), axis=1)
        re = 2.1 * d
        w7 = np.where(r < re, re / np.maximum(r, 1e-9) - 1, 0)
        for name, w in (("eq7", w7), ("W2d", wendland(r, 2 * d)), ("W3d", wendland(r, 3 * d)), ("W0.06m", wendland(r, 0.06))):
            res.setdefault(name, {}).setdefault(dep, []).append((w * p).sum() / w.sum())
print(path, f"d0={d}")
for name in res:
    row = []
    for lo, hi in ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0)):
        m = (t > lo + 1e-9) & (t <= hi + 1e-9)
        row.append(" / ".join(f"{np.mean(np.array(res[name][dep])[m])/(rg*dep)-1:+.3f}" for dep in deps))
    m = (t > 1.0 + 1e-9)
    sd = " / ".join(f"{np.std(np.array(res[name][dep])[m])/(rg*dep):.3f}" for dep in deps)
    print(f"  {name:7s}", " | ".join(row), "| frame sd after 1 s:", sd)
