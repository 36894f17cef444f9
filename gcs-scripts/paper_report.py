#!/usr/bin/env python3
"""Run `sitl paper --json` and compare our ISE with the paper's Table 2 from Python.

Usage:
    python gcs-scripts/paper_report.py [--sitl PATH] [--plant paper|mambo] [--seed N]

Prints, for every controller and perturbation state, the ratio of our ISE to the paper's
per axis, and exits non-zero if any run diverged. The same functions are importable
(`load_report`, `ratios`) for notebooks and campaign scripts.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from typing import Any

AXES = ("x", "y", "z", "roll", "pitch", "yaw")


def default_sitl() -> str:
    """The release `sitl` binary of this checkout, or $SITL_BIN."""
    here = os.path.dirname(os.path.abspath(__file__))
    return os.environ.get("SITL_BIN", os.path.join(here, "..", "target", "release", "sitl"))


def load_report(sitl: str, plant: str = "paper", seed: int | None = None,
                config_dir: str | None = None) -> dict[str, Any]:
    """Run the reproduction and return the parsed JSON report."""
    cmd = [sitl]
    if config_dir:
        cmd += ["--config-dir", config_dir]
    cmd += ["paper", "--json", "--no-files", "--plant", plant]
    if seed is not None:
        cmd += ["--seed", str(seed)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr.strip()}")
    return json.loads(done.stdout)


def ratios(report: dict[str, Any]) -> dict[tuple[str, bool], dict[str, float]]:
    """Our ISE divided by the paper's, per (controller, perturbed) and axis."""
    paper = {(r["controller"], r["perturbed"]): r["ise"] for r in report["paper_table2"]["runs"]}
    out: dict[tuple[str, bool], dict[str, float]] = {}
    for run in report["runs"]:
        key = (run["controller"], run["perturbed"])
        ref = paper[key]
        out[key] = {a: (run["ise"][a] / ref[a] if ref[a] > 0 else math.inf) for a in AXES}
    return out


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
