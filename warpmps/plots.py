"""Plots of a bridge run, like the paper's Fig. 5-7, and the times of its sequence of events.

    from warpmps.plots import bridge_figures
    paths, events = bridge_figures("out/bridge_small.h5", out_dir="out", prefix="bridge_small")

Needs matplotlib (Agg backend, no display).
"""

from __future__ import annotations

import os

import h5py
import numpy as np


def events(f):
    """Times of the paper's sequence of events, measured in the run (s, model time)."""
    t = f["series/time"][...]
    a = dict(f.attrs)
    face = float(a["deck_x"])
    pos = f["bodies/position"][...]
    rel = np.asarray(a["release_time"])
    released = np.array([[tt >= r for r in rel] for tt in t])
    out = {}
    near = (pos[:, :, 0] >= face - 0.5 * float(a["log_length"])) & released
    out["first log at the deck"] = float(t[np.argmax(near.any(axis=1))]) if near.any() else None
    past = (pos[:, :, 0] >= face + float(a["deck_length"])) & released
    out["first log passes under"] = float(t[np.argmax(past.any(axis=1))]) if past.any() else None
    lvl = f["series/level_upstream"][...]
    pre = t < (out["first log at the deck"] or t[-1])
    base = float(lvl[pre].mean()) if pre.any() else float(lvl[0])
    out["pre-jam upstream level (m)"] = base
    bank = float(a["bank_height"])
    over = lvl > bank
    out["upstream level above the banks (roads flooded)"] = float(t[np.argmax(over)]) if over.any() else None
    fates = [s.decode() if isinstance(s, bytes) else s for s in f["bodies/fate"][...]]
    out["fates"] = {k: fates.count(k) for k in sorted(set(fates))}
    return out



def bridge_figures(run_file, out_dir=".", prefix="bridge"):
    """Write PREFIX_levels.png (Fig. 6), PREFIX_blockage.png (Fig. 7) and PREFIX_tracks.png (Fig. 5)
    from a bridge run file; return (the three paths, the events dict)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, f"{prefix}_{k}.png") for k in ("levels", "blockage", "tracks")]
    with h5py.File(run_file, "r") as f:
        t = f["series/time"][...]
        a = dict(f.attrs)
        label = f"{a['case']} (d0 = {float(a['d0']):g} m, {a['device']})"
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, f["series/level_upstream"][...], label="1.0 m upstream of the deck face (x scale)")
        ax.plot(t, f["series/level_downstream"][...], label="just downstream of the deck")
        ax.axhline(float(a["deck_underside"]), color="k", lw=0.8, ls="--", label="deck underside / bank top")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("water level above the bed (m)")
        ax.set_title(label, fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(paths[0], dpi=120)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(t, f["series/projected_area_ratio"][...], color="C0")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("projected area ratio", color="C0")
        ax2 = ax.twinx()
        ax2.step(t, f["series/logs_in_range"][...], color="C3", where="post")
        ax2.set_ylabel("logs in range", color="C3")
        ax.set_title(label, fontsize=9)
        fig.tight_layout()
        fig.savefig(paths[1], dpi=120)
        plt.close(fig)

        pos = f["bodies/position"][...]
        rel = np.asarray(a["release_time"])
        fig, (ax, bx) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for k in range(pos.shape[1]):
            m = t >= rel[k]
            if m.sum() < 2:
                continue
            ax.plot(pos[m, k, 0], pos[m, k, 2], lw=0.8)
            bx.plot(pos[m, k, 0], pos[m, k, 1], lw=0.8)
        for axis in (ax, bx):
            axis.axvspan(float(a["deck_x"]), float(a["deck_x"]) + float(a["deck_length"]), color="0.8")
        ax.axhline(float(a["deck_underside"]), color="k", lw=0.8, ls="--")
        ax.set_ylabel("z (m, normal to the bed)")
        bx.set_ylabel("y (m)")
        bx.axhline(0.0, color="k", lw=0.8)
        bx.axhline(float(a["width"]), color="k", lw=0.8)
        bx.set_xlabel("x (m, along the bed)")
        ax.set_title(f"log centroid tracks, {label}", fontsize=9)
        fig.tight_layout()
        fig.savefig(paths[2], dpi=120)
        plt.close(fig)
        ev = events(f)
    return paths, ev
