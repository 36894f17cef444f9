"""`sitl paper --json` from Python: run the reproduction of the paper's circle experiment
and compare our ISE with the paper's Table 2 (used by paper_report.py, notebooks and
campaign scripts).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from typing import Any

AXES = ("x", "y", "z", "roll", "pitch", "yaw")


def default_sitl() -> str:
    """$SITL_BIN, else the release `sitl` binary of the checkout this package lives in."""
    checkout = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.environ.get("SITL_BIN", os.path.join(checkout, "target", "release", "sitl"))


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
