"""Cost and tightness of the obstacle-clearance certificate (planner.clearance).

For each scenario and resolution: distance evaluations, wall time of one certificate, the
certified bracket [lower_bound, min_distance], and a check against brute force (the minimum of
1,000,001 uniformly spaced samples must lie in the bracket, up to what those samples can miss).
Also the time of the dense uniform sampling the bound would need without branch and bound
(step 2 x resolution / v_bar). Prints a table; writes bench/results/clearance.json.

    PYTHONPATH=. python bench/clearance.py
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from functools import partial
from pathlib import Path

import numpy as np

from cdeform_env import load_scenario
from cdeform_env.planner.clearance import clearance_report, segment_speed_bound
from cdeform_env.planner.keyframes import segments_of
from cdeform_env.planner.obstacles import signed_distance

ROOT = Path(__file__).resolve().parents[1]


def _best_of(fn, repeats: int = 3) -> float:
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _brute(scen, n: int = 1_000_001) -> float:
    plan = scen.plan()
    t = np.linspace(plan.t0, plan.end_time, n)
    out = math.inf
    for a in range(0, n, 20_000):
        pos = plan.positions(t[a : a + 20_000])
        out = min(out, float(signed_distance(list(scen.obstacles), pos).min()))
    return out


def _dense_samples(plan, resolution: float) -> int:
    return sum(
        int(math.ceil(s.duration * float(segment_speed_bound(s).max()) / (2 * resolution))) + 1
        for s in segments_of(plan)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="narrow-passage,slanted-slot")
    ap.add_argument("--resolutions", default="0.002,0.0005,0.0001")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "clearance.json")
    args = ap.parse_args()
    rows = []
    for name in args.scenarios.split(","):
        scen = load_scenario(name)
        plan, obstacles = scen.plan(), list(scen.obstacles)
        brute = _brute(scen)
        for res in (float(x) for x in args.resolutions.split(",")):
            rep = clearance_report(plan, obstacles, scen.delta, scen.radius, resolution=res)
            wall = _best_of(
                partial(clearance_report, plan, obstacles, scen.delta, scen.radius, resolution=res)
            )
            rows.append(
                {
                    "scenario": name,
                    "resolution": res,
                    "evaluations": rep.n_samples,
                    "dense_samples_needed": _dense_samples(plan, res),
                    "seconds": wall,
                    "lower_bound": rep.lower_bound,
                    "min_distance": rep.min_distance,
                    "brute_force_min": brute,
                    "bracket_holds": bool(rep.lower_bound <= brute + 1e-9),
                    "speed_bound": rep.speed_bound,
                }
            )
    head = f"{'scenario':16} {'res mm':>7} {'evals':>7} {'dense':>8} {'ms':>8} "
    head += f"{'lower':>9} {'min':>9} {'brute':>9} ok"
    print(head)
    for r in rows:
        print(
            f"{r['scenario']:16} {r['resolution'] * 1e3:7.2f} {r['evaluations']:7d} "
            f"{r['dense_samples_needed']:8d} {r['seconds'] * 1e3:8.1f} {r['lower_bound']:9.5f} "
            f"{r['min_distance']:9.5f} {r['brute_force_min']:9.5f} {r['bracket_holds']}"
        )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"load_average_1min": load, "rows": rows}, indent=2) + "\n")
    print(f"load average {load}; wrote {args.out}")


if __name__ == "__main__":
    main()
