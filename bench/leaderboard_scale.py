"""Leaderboard scale-out benchmark: `--jobs 2` (a process pool) against `--ray` (a local Ray
instance with 2 CPUs) on this machine, the per-flight cost, Ray's per-task overhead, and a
projection of the standard suite's wall time on 10 and 100 nodes.

    python bench/leaderboard_scale.py                       # quick + standard, every built-in
    python bench/leaderboard_scale.py --suites quick        # a short run
    python bench/leaderboard_scale.py --overhead-tasks 200  # tasks of the overhead probe

Each suite is flown from an empty cache by both backends with the same flight function (the
leaderboard's own fly_entry, timed inside the worker, so the per-flight cost is the flight's
own, without scheduling). Ray's start-up (ray.init of a local instance and its shutdown) is
measured apart, and so is the per-task overhead: `--overhead-tasks` flights of a function that
does no flying (it writes a one-line report) through the same ray_backend path, against the
same on the process pool. Both backends' metrics are compared flight by flight (they must be
identical). The projection assumes nodes like this machine (2 cores each) and independent
flights: wall(N) = Ray start-up + max((sum of flight times + flights x per-task overhead) / 2N,
longest flight + per-task overhead), as measured and scaled to a lab of `--lab` controllers;
`--reproject` recomputes it from the saved JSON. Writes a rich table to stdout and JSON
to bench/results/leaderboard_scale.json.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without relying on the editable install
    sys.path.insert(0, str(ROOT))

from rich.console import Console  # noqa: E402
from rich.table import Table  # noqa: E402

import agents  # noqa: E402
from cdeform_env.leaderboard import SUITES, run_leaderboard, suite_entries  # noqa: E402
from cdeform_env.runs import fly_entry  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "leaderboard_scale.json"
CORES_PER_NODE = 2


def timed_fly(log: str, *args: Any) -> dict[str, Any]:
    """fly_entry, appending its own wall time to log (one JSON line per flight)."""
    t = time.perf_counter()
    metrics = fly_entry(*args)
    line = json.dumps({"entry": Path(args[-1]).name, "s": time.perf_counter() - t})
    with open(log, "a") as fh:
        fh.write(line + "\n")
    return metrics


def noop_fly(controller, scenario, overrides, env_options, seed, out_dir) -> dict[str, Any]:
    """No flight: a one-line report and fixed metrics (what a task costs beside its work)."""
    (Path(out_dir) / "report.html").write_text("<html></html>")
    return {
        "collisions": 0,
        "crashes": 0,
        "fraction_outside_delta": 0.0,
        "rms_tracking_error": 0.01,
        "max_tracking_error": 0.02,
    }


def load() -> str:
    """The 1/5/15-minute load averages (other engineers share this machine)."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def ray_startup() -> float:
    """Seconds to start a local Ray instance (2 CPUs) and shut it down."""
    import ray

    from cdeform_env.leaderboard.ray_backend import connect

    t = time.perf_counter()
    connect("local", num_cpus=CORES_PER_NODE)
    ray.shutdown()
    return time.perf_counter() - t


def fly_suite(suite: str, controllers: list[str], backend: str, work: Path) -> dict[str, Any]:
    """One leaderboard run from an empty cache; wall time and the flights' own times."""
    out = work / f"{suite}-{backend}"
    log = work / f"{suite}-{backend}.jsonl"
    kw: dict[str, Any] = {"jobs": 2} if backend == "jobs2" else {"jobs": 2, "ray": "local"}
    load_before = load()
    t = time.perf_counter()
    board = run_leaderboard(
        controllers,
        suite,
        out_dir=out,
        fly_fn=functools.partial(timed_fly, str(log)),
        progress=False,
        **kw,
    )
    wall = time.perf_counter() - t
    flights = [json.loads(x)["s"] for x in log.read_text().splitlines()]
    return {
        "wall_s": round(wall, 2),
        "flights": len(flights),
        "flight_mean_s": round(statistics.mean(flights), 3),
        "flight_max_s": round(max(flights), 3),
        "flight_sum_s": round(sum(flights), 2),
        "load_before": load_before,
        "load_after": load(),
        "entries": board["entries"],
    }


def overhead(n: int, work: Path) -> dict[str, float]:
    """Per-task seconds of the process pool and of Ray (start-up excluded) on no-op flights."""
    from cdeform_env.leaderboard import SuiteEntry

    suite = [SuiteEntry(f"e{i}", "paper-2d") for i in range(n)]
    out: dict[str, float] = {}
    for backend, kw in (("jobs2", {"jobs": 2}), ("ray", {"jobs": 2, "ray": "local"})):
        t = time.perf_counter()
        run_leaderboard(
            ["pid"], suite, out_dir=work / f"noop-{backend}", fly_fn=noop_fly, progress=False, **kw
        )
        out[f"{backend}_wall_s"] = round(time.perf_counter() - t, 2)
    start = ray_startup()
    out["ray_startup_s"] = round(start, 2)
    out["ray_per_task_s"] = round((out["ray_wall_s"] - start) / n, 4)
    out["jobs2_per_task_s"] = round(out["jobs2_wall_s"] / n, 4)
    out["tasks"] = n
    return out


def projection(
    n_flights: float, sum_s: float, max_s: float, per_task: float, start: float, nodes: int
) -> float:
    """Projected wall seconds on `nodes` nodes of CORES_PER_NODE cores (see the docstring)."""
    slots = CORES_PER_NODE * nodes
    return round(start + max((sum_s + per_task * n_flights) / slots, max_s + per_task), 1)


def add_projections(results: dict[str, Any], nodes: list[int], lab: int) -> None:
    """projection_s per suite (as measured, and for `lab` controllers) from the measurements."""
    over = results["overhead"]
    scale = lab / len(results["controllers"])
    for r in results["suites"].values():
        flights = r["jobs2"]["flights"]
        sum_s = statistics.mean([r[b]["flight_sum_s"] for b in ("jobs2", "ray")])
        max_s = max(r[b]["flight_max_s"] for b in ("jobs2", "ray"))
        args = (max_s, over["ray_per_task_s"], over["ray_startup_s"])
        r["projection_s"] = {str(n): projection(flights, sum_s, *args, n) for n in nodes}
        r[f"projection_{lab}_controllers_s"] = {
            str(n): projection(flights * scale, sum_s * scale, *args, n) for n in [1, *nodes]
        }


def git_revision() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, write the JSON."""
    p = argparse.ArgumentParser(prog="python bench/leaderboard_scale.py")
    p.add_argument("--suites", default="quick,standard")
    p.add_argument("--controllers", default=",".join(agents.BUILTIN))
    p.add_argument("--overhead-tasks", type=int, default=100)
    p.add_argument("--nodes", default="10,100", help="cluster sizes of the projection")
    p.add_argument("--lab", type=int, default=10, help="controllers of the projected lab")
    p.add_argument(
        "--reproject",
        action="store_true",
        help="recompute the projections of the saved JSON (no flights)",
    )
    args = p.parse_args(argv)
    nodes = [int(n) for n in args.nodes.split(",")]
    if args.reproject:
        results = json.loads(RESULTS.read_text())
        add_projections(results, nodes, args.lab)
        return report(results, nodes, args.lab)
    suites = [s for s in args.suites.split(",") if s]
    for s in suites:
        suite_entries(s)  # ValidationError on an unknown suite
    controllers = [c for c in args.controllers.split(",") if c]
    import ray

    results: dict[str, Any] = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "git": git_revision(),
        "ray": ray.__version__,
        "controllers": controllers,
        "command": "python bench/leaderboard_scale.py " + " ".join(argv or sys.argv[1:]),
        "suites": {},
    }
    with tempfile.TemporaryDirectory(prefix="lb-scale-") as tmp:
        work = Path(tmp)
        results["overhead"] = overhead(args.overhead_tasks, work)
        for suite in suites:
            runs = {b: fly_suite(suite, controllers, b, work) for b in ("jobs2", "ray")}
            same = runs["jobs2"].pop("entries") == runs["ray"].pop("entries")
            results["suites"][suite] = {
                **runs,
                "identical_metrics": same,
                "ray_over_jobs2": round(runs["ray"]["wall_s"] / runs["jobs2"]["wall_s"], 3),
                "entries_per_seed": len(SUITES[suite]),
            }
    results["load_end"] = load()
    add_projections(results, nodes, args.lab)
    return report(results, nodes, args.lab)


def report(results: dict[str, Any], nodes: list[int], lab: int) -> int:
    """Print the table and write the JSON."""
    over = results["overhead"]
    table = Table(title="leaderboard wall time: --jobs 2 vs --ray (local instance, 2 CPUs)")
    for col in (
        "suite",
        "flights",
        "jobs 2 (s)",
        "ray (s)",
        "ray / jobs",
        "flight mean (s)",
        "flight max (s)",
        "same metrics",
        *(f"proj. {n} nodes (s)" for n in nodes),
    ):
        table.add_column(col, justify="right")
    for suite, r in results["suites"].items():
        table.add_row(
            suite,
            str(r["jobs2"]["flights"]),
            f"{r['jobs2']['wall_s']:.1f}",
            f"{r['ray']['wall_s']:.1f}",
            f"{r['ray_over_jobs2']:.2f}",
            f"{r['jobs2']['flight_mean_s']:.2f}",
            f"{r['jobs2']['flight_max_s']:.2f}",
            "yes" if r["identical_metrics"] else "NO",
            *(f"{r['projection_s'][str(n)]:.1f}" for n in nodes),
        )
    console = Console(width=170)
    console.print(table)
    console.print(
        f"overhead ({over.get('tasks', '?')} no-op flights): "
        f"Ray start-up {over['ray_startup_s']} s, "
        f"per task {1000 * over['ray_per_task_s']:.1f} ms on Ray, "
        f"{1000 * over['jobs2_per_task_s']:.1f} ms on the process pool; "
        f"load at the end {results.get('load_end')}"
    )
    for suite, r in results["suites"].items():
        proj = ", ".join(
            f"{n} nodes {v:.0f} s" for n, v in r[f"projection_{lab}_controllers_s"].items()
        )
        console.print(f"{suite} for {lab} controllers, projected: {proj}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    console.print(f"written: {RESULTS.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
