"""Plots of a bridge run (like the paper's Fig. 5-7) from its run file (see warpmps.plots).

    python benchmarks/bridge_plots.py out/bridge/bridge.h5 --out docs/img --prefix bridge
"""

from __future__ import annotations

import argparse
import json

from warpmps.plots import bridge_figures


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--prefix", default="bridge")
    args = ap.parse_args()
    paths, ev = bridge_figures(args.run, args.out, args.prefix)
    print("\n".join(paths))
    print(json.dumps(ev, indent=1))


if __name__ == "__main__":
    main()
