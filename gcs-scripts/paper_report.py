#!/usr/bin/env python3
"""Run `sitl paper --json` and compare our ISE with the paper's Table 2 from Python.

Usage:
    python gcs-scripts/paper_report.py [--sitl PATH] [--plant paper|mambo] [--seed N]

Prints, for every controller and perturbation state, the ratio of our ISE to the paper's
per axis, and exits non-zero if any run diverged. The functions (`load_report`, `ratios`)
are mambo_gcs.paper_report's, for notebooks and campaign scripts.
"""

from __future__ import annotations

import argparse
import sys

from mambo_gcs.paper_report import AXES, default_sitl, load_report, ratios


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sitl", default=default_sitl(), help="path to the sitl binary")
    parser.add_argument("--plant", choices=["paper", "mambo"], default="paper")
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    report = load_report(args.sitl, args.plant, args.seed)
    print(f"{report['scenario']} on the {report['plant']} plant: our ISE / paper's ISE")
    print(f"{'law':<6}{'pert':<6}" + "".join(f"{a:>10}" for a in AXES))
    for (law, pert), r in ratios(report).items():
        print(f"{law:<6}{str(pert):<6}" + "".join(f"{r[a]:>10.3g}" for a in AXES))
    diverged = [r["controller"] for r in report["runs"] if r["diverged"]]
    if diverged:
        print(f"diverged: {', '.join(diverged)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
