"""Still-water pressure at three resolutions, read two ways (issue 19): the ``hydrostatic`` case
(defaults otherwise, 2 s) at each d0, its probes' series (the case's sensor), and from its
particle frames the pressure at the probe points re-read with both probe weights
(:mod:`warpmps.kernels.probes`): eq. 7's within r_e, and the Wendland C2 sensor of radius 3 d0.
For each it gives the means over 0.5-1.0, 1.0-1.5 and 1.5-2.0 s relative to rho g h, and the
scatter of the frame samples after 1 s. (The re-read means are of the frames, instantaneous
samples at the output times from the positions after the step; the case's own probes average
every step's pressure at the predicted positions. On the 0.02 m run the two agree to 0.2 %.) A least-squares line p = rho g s (depth - delta) through
the interior water's pressures (3 d0 from the side walls, depth 0.25-0.8 H) over the last two
windows gives the slope s and the offset delta. Last, the share of the artificial viscous
pressure q_ij (:mod:`warpmps.kernels.artificial_viscosity`) in the pair pressures that hold the
water up around the first probe's depth (1.5-2.0 s, every fifth frame).

    python benchmarks/hydrostatic_probes.py --d0 0.02,0.0133,0.01 --out /tmp/hs3 --json hs3.json
    python benchmarks/hydrostatic_probes.py --from /tmp/hs3 ...   # re-read runs made before
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import h5py
import numpy as np

WINDOWS = ((0.5, 1.0), (1.0, 1.5), (1.5, 2.0))


def wendland(r, radius):
    q = np.clip(r / radius, 0.0, 1.0)
    return (1.0 - q) ** 4 * (1.0 + 4.0 * q)


def read_probes(frames, points, d0, re_ratio, rho_g, depths):
    """Per weight, per frame, per probe: the Shepard average of the water's pressure / (rho g h),
    with eq. 7's weight (r_e = re_ratio d) and the 3 d0 Wendland sensor of the case's default."""
    t, off = frames["time"][:], frames["offset"][:]
    kind = frames["kind"][:]
    out = {"mps_eq7": [], "sensor_3d0": []}
    for k in range(len(t)):
        s = slice(off[k], off[k + 1])
        water = kind[s] == 0
        x, p, d = frames["position"][s][water], frames["pressure"][s][water], frames["diameter"][s][water]
        row7, rowW = [], []
        for xk in points:
            r = np.linalg.norm(x - xk, axis=1)
            re = re_ratio * d
            w7 = np.where((r < re) & (r > 0), re / np.maximum(r, 1e-12) - 1.0, 0.0)
            wW = wendland(r, 3.0 * d0)
            row7.append((w7 * p).sum() / w7.sum())
            rowW.append((wW * p).sum() / wW.sum())
        out["mps_eq7"].append(np.array(row7) / (rho_g * depths))
        out["sensor_3d0"].append(np.array(rowW) / (rho_g * depths))
    return t, {k: np.array(v) for k, v in out.items()}


def line_fit(frames, d0, depth_h, length, width, rho_g, lo, hi):
    t, off, kind = frames["time"][:], frames["offset"][:], frames["kind"][:]
    dep, pres = [], []
    for k in np.nonzero((t > lo + 1e-9) & (t <= hi + 1e-9))[0]:
        s = slice(off[k], off[k + 1])
        water = kind[s] == 0
        x, p = frames["position"][s][water], frames["pressure"][s][water]
        inner = (np.abs(x[:, 0] - length / 2) < length / 2 - 3 * d0) & (np.abs(x[:, 1] - width / 2) < width / 2 - 3 * d0)
        h = depth_h - x[inner, 2]
        m = (h > 0.25 * depth_h) & (h < 0.8 * depth_h)
        dep.append(h[m]); pres.append(p[inner][m])
    h, p = np.concatenate(dep), np.concatenate(pres)
    (a, b), *_ = np.linalg.lstsq(np.vstack([h, np.ones_like(h)]).T, p, rcond=None)
    return {"slope_over_rho_g": float(a / rho_g), "offset_m": float(-b / a), "offset_d0": float(-b / a / d0)}


def viscous_share(frames, d0, depth_h, length, width, depth, alpha, c, rho0, re_ratio):
    """sum q_ij w z^2/r^2 / sum (p_i + p_j) w z^2/r^2 over the pairs of interior water particles
    within 1.5 d0 of the given depth (the vertical part of eq. 2's sum, where the weight is carried)."""
    t, off, kind_all = frames["time"][:], frames["offset"][:], frames["kind"][:]
    re, arcd = re_ratio * d0, alpha * rho0 * c * d0
    q_sum = p_sum = 0.0
    for k in np.nonzero((t > 1.5 + 1e-9) & (t <= 2.0 + 1e-9))[0][::5]:
        s = slice(off[k], off[k + 1])
        x, v, p, kind = frames["position"][s].astype(float), frames["velocity"][s].astype(float), frames["pressure"][s], kind_all[s]
        sel = np.nonzero((kind == 0) & (np.abs(x[:, 0] - length / 2) < length / 2 - 3 * d0)
                         & (np.abs(x[:, 1] - width / 2) < width / 2 - 3 * d0) & (np.abs(depth_h - x[:, 2] - depth) < 1.5 * d0))[0]
        for i in sel:
            rij = x - x[i]
            r2 = (rij ** 2).sum(1)
            m = (r2 > 0) & (r2 < re * re) & (kind != 2)  # every non-dummy neighbour, as eq. 2's sum
            q = arcd * np.maximum(-np.einsum("ij,ij->i", v[m] - v[i], rij[m]), 0.0) / (r2[m] + 0.01 * d0 * d0)
            wz = (re / np.sqrt(r2[m]) - 1.0) * rij[m, 2] ** 2 / r2[m]
            q_sum += float((wz * q).sum())
            p_sum += float((wz * (p[i] + p[m])).sum())
    return q_sum / p_sum


def analyse(run_dir, d0, settings):
    with h5py.File(os.path.join(run_dir, "hydrostatic.h5")) as f:
        attrs = dict(f.attrs)
        ts, ps = f["series/time"][:], f["series/probe_pressure"][:]
        pa = f["series/probe_pressure"].attrs
        depths, points = np.asarray(pa["depths"]), np.asarray(pa["points"])
        weight = pa["weight"] if "weight" in pa else "mps (eq. 7)"
        vmax = f["series/max_speed"][:]
    H, L, W = (float(attrs[k]) for k in ("still_water_depth", "tank_length", "tank_width"))
    import warpmps
    from warpmps.cli import parse_sets

    solver = warpmps.make_case("hydrostatic", {"d0": str(d0), **parse_sets(settings)}, strings=True).solver
    rho_g = solver.rho0 * float(np.linalg.norm(solver.gravity))
    rel = ps / (rho_g * depths)
    res = {"d0": d0, "particles_deep": round(H / d0), "case_probe_weight": str(weight), "depths": depths.tolist(),
           "case_probes": {f"{lo}-{hi}": (rel[(ts > lo + 1e-9) & (ts <= hi + 1e-9)].mean(0) - 1).tolist() for lo, hi in WINDOWS},
           "max_speed_last_0.25s": float(vmax[ts > 1.75].max())}
    with h5py.File(os.path.join(run_dir, "hydrostatic.frames.h5")) as f:
        fr = f["frames"]
        t, reads = read_probes(fr, points, d0, solver.re_ratio, rho_g, depths)
        for name, v in reads.items():
            res[name] = {f"{lo}-{hi}": (v[(t > lo + 1e-9) & (t <= hi + 1e-9)].mean(0) - 1).tolist() for lo, hi in WINDOWS}
            res[name]["frame_sd_after_1s"] = v[t > 1.0].std(0).tolist()
        res["line_fit_1.0-2.0"] = line_fit(fr, d0, H, L, W, rho_g, 1.0, 2.0)
        res["viscous_share_at_first_probe"] = viscous_share(fr, d0, H, L, W, float(depths[0]), solver.artificial_viscosity, solver.sound_speed,
                                                            solver.rho0, solver.re_ratio)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--d0", default="0.02,0.0133,0.01")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default="hydrostatic_probes")
    ap.add_argument("--from", dest="source", default=None, help="a directory of earlier runs (DIR/d0_<d0>/hydrostatic.h5 and .frames.h5)")
    ap.add_argument("--set", action="append", default=[], help="a scene or solver setting, as for warpmps run --set")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    import warp

    print(f"# hydrostatic_probes.py --d0 {a.d0} --device {a.device} --set {a.set}{' --from ' + a.source if a.source else ''}; "
          f"warp {warp.config.version}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    rows = []
    for text in a.d0.split(","):
        d0 = float(text)
        run_dir = os.path.join(a.source or a.out, f"d0_{text}")
        if a.source is None:
            cmd = [sys.executable, "-m", "warpmps", "run", "hydrostatic", "--device", a.device, "--d0", text, "--frames", "--no-usd",
                   "--quiet", "--out", run_dir] + [x for s in a.set for x in ("--set", s)]
            subprocess.run(cmd, check=True)
        r = analyse(run_dir, d0, a.set)
        rows.append(r)
        print(f"d0 = {d0} m ({r['particles_deep']} deep), case probes ({r['case_probe_weight']}):",
              " | ".join(f"{w}: " + " / ".join(f"{100 * v:+.1f} %" for v in r["case_probes"][w]) for w in r["case_probes"]))
        for name in ("mps_eq7", "sensor_3d0"):
            print(f"   {name:10s}", " | ".join(f"{w}: " + " / ".join(f"{100 * v:+.1f} %" for v in r[name][w]) for w in r["case_probes"]),
                  "| frame sd after 1 s:", " / ".join(f"{100 * v:.1f} %" for v in r[name]["frame_sd_after_1s"]))
        fit = r["line_fit_1.0-2.0"]
        print(f"   line fit 1.0-2.0 s: slope {fit['slope_over_rho_g']:.4f} rho g, zero {1000 * fit['offset_m']:.2f} mm ({fit['offset_d0']:.2f} d0) below the surface")
        print(f"   artificial viscous pressure's share of the pair pressures at {r['depths'][0]} m: {100 * r['viscous_share_at_first_probe']:.2f} %")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"case": "hydrostatic", "device": a.device, "settings": a.set, "runs": rows}, f, indent=1)


if __name__ == "__main__":
    main()
