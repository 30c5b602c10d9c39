"""Draw docs/img/dam_break_small.png, the README's picture: the default case (warpmps run).

    python docs/img/make_dam_break_small.py     # about 25 s on one CPU core

Three snapshots of the water (coloured by pressure) and walls of the quasi-2D dam break at
a / d0 = 10, and its surge front against Martin & Moyce (1952).
"""

import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import warpmps  # noqa: E402
from warpmps.validation import dam_break_front_error, martin_moyce  # noqa: E402


def main(out=os.path.join(os.path.dirname(os.path.abspath(__file__)), "dam_break_small.png")):
    sim = warpmps.Simulation("dam_break_small", device="cpu")
    a = sim.attrs["column_width"]
    scale = math.sqrt(a / (2 * 9.81))  # t = T sqrt(a / 2g)
    shots = []
    for T in (0.035, 1.5, 3.0):  # the first after one output interval: pressure is computed by the first step
        sim.run(T * scale - sim.time)
        shots.append((sim.time, sim.positions("fluid"), sim.pressures("fluid"), sim.positions("wall")))
    sim.run(sim.case.run.duration - sim.time)
    wy = sim.attrs["tank_width"]
    p_ref = 1000.0 * 9.81 * 2 * a  # hydrostatic pressure at the foot of the column (Pa)
    fig, axes = plt.subplots(1, 6, figsize=(13.5, 2.5), gridspec_kw={"width_ratios": [1, 1, 1, 0.05, 0.25, 0.9], "wspace": 0.15})
    axes[4].axis("off")  # room for the colour bar's labels
    for ax, (sim_t, x, p, w) in zip(axes, shots):
        w = w[(w[:, 1] >= 0) & (w[:, 1] <= wy)]  # the floor and end walls, not the slab's side walls
        ax.scatter(w[:, 0], w[:, 2], s=3, c="0.55", lw=0)
        sc = ax.scatter(x[:, 0], x[:, 2], s=5, c=p, cmap="viridis", vmin=0, vmax=p_ref, lw=0)
        ax.set_aspect("equal")
        ax.set_xlim(-0.03, 4 * a + 0.03)
        ax.set_ylim(-0.03, 2.25 * a + 0.03)
        ax.set_title(f"t = {sim_t:.3f} s  (T = {sim_t / scale:.2g})", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(sc, cax=axes[3], label="pressure (Pa)")
    t, front = sim.series_array("time"), sim.series_array("front_position")
    T_sim, Z_sim = t / scale, front / a
    te, ze = martin_moyce()
    *_, rms = dam_break_front_error(t, front, a)
    ax = axes[5]
    ax.plot(T_sim, Z_sim, label="warpmps, a/d0 = 10")
    sel = te <= T_sim.max()
    ax.plot(te[sel], ze[sel], "o", ms=3, label="Martin & Moyce 1952")
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("front Z = x/a")
    ax.yaxis.set_label_position("right")
    ax.yaxis.tick_right()
    ax.set_title(f"surge front (RMS error {100 * rms:.1f} %)", fontsize=9)
    ax.legend(fontsize=7)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}; front RMS relative error {rms:.3f}")


if __name__ == "__main__":
    main()
