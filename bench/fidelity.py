"""Calibration evidence: the simulator's figures beside published real-flight figures.

    python bench/fidelity.py                  # every flight (a few minutes), table + JSON
    python bench/fidelity.py --write-docs     # also rewrites the table in docs/fidelity.md

Each row flies the default ``crazyflie`` profile (Crazyflie 2.1 + Loco deck, motor lag, drag,
ground effect, downwash, unit spread, the onboard firmware at its rates on its onboard
estimate) unless it says otherwise, and sets one measured figure beside the published one it
should be read against (sources in docs/reference.md §6-§7 and docs/fidelity_facts.md):

- hover with motion capture, one drone: Crazyswarm (Preiss et al., ICRA 2017, Table II)
  reports 0.58 cm hover error at 100 Hz position updates (the profile's unmodelled-disturbance
  force is calibrated to it, so this row checks the calibration, not a prediction);
- a figure-8 with motion capture and the Mellinger controller, 1 and 9 drones (3 x 3 at 0.5 m,
  one height), timed to Crazyswarm's 1.5 m/s peak speed: Crazyswarm reports < 2 cm mean
  Euclidean error per vehicle at 0.76 m/s mean and 1.5 m/s peak speed;
- the same figure-8 with the firmware PID: no published figure; its position loop has no
  feed-forward, so it should trail the reference by 1/Kp = 0.5 s (the lag that best aligns the
  flown path with the reference is measured);
- hover with Loco positioning: Bitcraze quotes "accuracy in the 10 cm range";
- paper-3d (the paper's scenario) with both controllers on both profiles: the numbers the
  leaderboard ranks, and what the ``ideal`` profile gives for comparison.

Errors are TRUE position minus reference (the scorecard's), after the first second.
Writes bench/results/fidelity.json.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without relying on the editable install
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from rich.console import Console  # noqa: E402
from rich.progress import track  # noqa: E402
from rich.table import Table  # noqa: E402

from bench.figure8 import figure8_curve, figure8_rows, write_poly7_csv  # noqa: E402
from cdeform_env.common import strict_json  # noqa: E402
from cdeform_env.flight.recording import Recording  # noqa: E402
from cdeform_env.planner.scenario import Scenario, load_scenario  # noqa: E402
from cdeform_env.runs import fly_scenario  # noqa: E402

#: Crazyswarm's figure-8: 0.76 m/s mean, 1.5 m/s peak speed (Preiss et al. 2017). This figure-8
#: starts and ends at rest (minimum-jerk phase), so its peak is 2.7x its mean: it is timed to the
#: published PEAK speed (what sets the tilt and the tracking error), its mean is then lower.
FIGURE8_PEAK_SPEED = 1.5
FIGURE8_A, FIGURE8_B = 1.0, 1.0  # x amplitude 1 m, y amplitude 0.5 m
SETTLE = 1.0  # s excluded at the start of every flight


def _hover(positions: list[list[float]], seconds: float) -> Scenario:
    return load_scenario(
        {
            "name": "hover",
            "initial_positions": positions,
            "final": {"principal_strains": [1.0, 1.0, 1.0]},
            "duration": seconds,
            "hold": 0.0,
        }
    )


def _figure8(folder: Path, starts: list[list[float]]) -> tuple[Scenario, dict[str, float]]:
    """A one-loop figure-8 per drone (relative: offset to its start), peak speed 1.5 m/s."""
    u = np.linspace(0.0, 1.0, 20001)
    xy = figure8_curve(u, 1.0, FIGURE8_A, FIGURE8_B)  # the loop over unit time
    length = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    unit_peak = float(np.linalg.norm(np.gradient(xy, u, axis=0), axis=1).max())
    period = round(unit_peak / FIGURE8_PEAK_SPEED, 2)
    rows = figure8_rows(T=period, pieces=max(8, int(period / 0.25)), a=FIGURE8_A, b=FIGURE8_B)
    csv = write_poly7_csv(folder / "figure8.csv", rows)
    t = np.linspace(0.0, period, 4001)
    speed = np.linalg.norm(
        np.gradient(figure8_curve(t, period, FIGURE8_A, FIGURE8_B), t, axis=0), axis=1
    )
    scen = load_scenario(
        {
            "name": f"figure8-x{len(starts)}",
            "initial_positions": starts,
            "trajectories": {f"cf{i + 1}": str(csv) for i in range(len(starts))},
            "relative": True,
            "hold": 1.0,
        }
    )
    return scen, {
        "period_s": period,
        "mean_speed": length / period,
        "max_speed": float(speed.max()),
    }


def _errors(rec: Recording) -> np.ndarray:
    """(K, N) true tracking errors after the settling second."""
    keep = rec.t >= SETTLE
    return np.linalg.norm(rec.position[keep] - rec.reference[keep], axis=2)


def _best_lag(rec: Recording, scen: Scenario) -> float:
    """The delay tau (s) minimising the mean |p(t) - r(t - tau)| (the PID's trailing time)."""
    plan = scen.plan()
    keep = (rec.t >= SETTLE) & (rec.t <= scen.t0 + scen.duration)
    t, pos = rec.t[keep], rec.position[keep]
    lags = np.arange(0.0, 1.0, 0.01)
    cost = [np.linalg.norm(pos - plan.sample(t - lag).positions, axis=2).mean() for lag in lags]
    return float(lags[int(np.argmin(cost))])


def flights(tmp: Path) -> list[dict[str, Any]]:
    """Fly every row; returns the rows (sim figure, published figure, command)."""
    one = [[2.0, 2.0, 1.0]]
    grid = [[1.5 + 0.5 * i, 1.5 + 0.5 * j, 1.0] for i in range(3) for j in range(3)]
    f8_one, speeds = _figure8(tmp, one)
    f8_nine, _ = _figure8(tmp, grid)
    cmd = "python bench/fidelity.py"
    rows: list[dict[str, Any]] = []

    def add(name, scen, controller, published, metric, env_options=None):
        rec = fly_scenario(scen, controller, seed=0, env_options=env_options or {})
        err = _errors(rec)
        value = {
            "mean": float(err.mean()),
            "rms": float(np.sqrt((err**2).mean())),
            "max": float(err.max()),
        }
        row = {
            "name": name,
            "scenario": scen.name,
            "controller": controller,
            "env_options": env_options or {},
            "mean_cm": 100 * value["mean"],
            "rms_cm": 100 * value["rms"],
            "max_cm": 100 * value["max"],
            "metric": metric,
            "published": published,
            "events": len(rec.events),
            "command": cmd,
        }
        return rec, row

    jobs = [
        (
            "hover, mocap, 1 drone",
            _hover(one, 20.0),
            "mellinger",
            None,
            "mean",
            "0.58 cm hover error at 100 Hz mocap (Crazyswarm, Table II)",
        ),
        (
            "figure-8, mocap, mellinger, 1 drone",
            f8_one,
            "mellinger",
            None,
            "mean",
            "< 2 cm mean error per vehicle, 1.5 m/s peak (Crazyswarm)",
        ),
        (
            "figure-8, mocap, mellinger, 3 x 3",
            f8_nine,
            "mellinger",
            None,
            "mean",
            "< 2 cm mean error per vehicle, swarms 1 ... 49 (Crazyswarm)",
        ),
        (
            "figure-8, mocap, firmware PID, 1 drone",
            f8_one,
            "pid",
            None,
            "mean",
            "no published figure; no feed-forward: trails by 1/Kp = 0.5 s",
        ),
        (
            "hover, Loco (LPS), 1 drone",
            _hover(one, 10.0),
            "mellinger",
            {"positioning": "lps"},
            "rms",
            '"accuracy in the 10 cm range" (Bitcraze)',
        ),
        (
            "paper-3d, mellinger",
            load_scenario("paper-3d"),
            "mellinger",
            None,
            "rms",
            "Crazyswarm's < 2 cm (slower than its figure-8)",
        ),
        (
            "paper-3d, firmware PID",
            load_scenario("paper-3d"),
            "pid",
            None,
            "rms",
            "lag 0.5 s x the paper's speeds",
        ),
        (
            "paper-3d, mellinger, ideal profile",
            load_scenario("paper-3d"),
            "mellinger",
            {"profile": "ideal"},
            "rms",
            "(idealised world: no published counterpart)",
        ),
        (
            "paper-3d, firmware PID, ideal profile",
            load_scenario("paper-3d"),
            "pid",
            {"profile": "ideal"},
            "rms",
            "(idealised world: no published counterpart)",
        ),
    ]
    for name, scen, ctrl, opts, metric, published in track(jobs, description="flying"):
        rec, row = add(name, scen, ctrl, published, metric, opts)
        if scen.name.startswith("figure8"):
            row.update({k: round(v, 3) for k, v in speeds.items()})
        if ctrl == "pid" and scen.name.startswith("figure8"):
            row["best_lag_s"] = _best_lag(rec, scen)
        rows.append(row)
    return rows


def _table(rows: list[dict[str, Any]]) -> Table:
    table = Table(title="cdeform fidelity: sim beside published real flights")
    for col in ("flight", "sim", "published"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(r["name"], _sim_text(r), r["published"])
    return table


def _sim_text(r: dict[str, Any]) -> str:
    text = f"{r['metric']} {r[r['metric'] + '_cm']:.2f} cm (max {r['max_cm']:.2f})"
    if "best_lag_s" in r:
        text += f", trails by {r['best_lag_s']:.2f} s"
    if r["events"]:
        text += f", {r['events']} events"
    return text


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table of docs/fidelity.md."""
    lines = ["| flight | sim (this project) | published (real Crazyflies) |", "|---|---|---|"]
    lines += [f"| {r['name']} | {_sim_text(r)} | {r['published']} |" for r in rows]
    f8 = next((r for r in rows if "mean_speed" in r), None)
    if f8:
        lines.append("")
        lines.append(
            f"Figure-8: one loop (x amplitude 1 m, y 0.5 m) of {f8['period_s']} s, starting and "
            f"ending at rest, mean speed {f8['mean_speed']:.2f} m/s, peak {f8['max_speed']:.2f} "
            "m/s (Crazyswarm's: 0.76 and 1.5 m/s, flown three times)."
        )
    return "\n".join(lines)


def write_docs(rows: list[dict[str, Any]], path: Path) -> None:
    """Replace the block between the table markers of docs/fidelity.md."""
    text = path.read_text()
    block = f"<!-- fidelity-table -->\n{markdown(rows)}\n<!-- /fidelity-table -->"
    new, n = re.subn(r"<!-- fidelity-table -->.*?<!-- /fidelity-table -->", block, text, flags=re.S)
    if n != 1:
        raise SystemExit(f"{path}: no table markers to replace")
    path.write_text(new)


def main(argv: list[str] | None = None) -> int:
    """Fly, print, write JSON (and the docs table with --write-docs)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--write-docs", action="store_true", help="rewrite docs/fidelity.md's table")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "fidelity.json")
    args = ap.parse_args(argv)
    console = Console() if sys.stdout.isatty() else Console(width=140)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cdeform-fidelity-") as tmp:
        rows = flights(Path(tmp))
    console.print(_table(rows))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "benchmark": "fidelity",
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "wall_s": time.perf_counter() - t0,
        "rows": rows,
    }
    args.out.write_text(strict_json.dumps(result, indent=2) + "\n")
    console.print(f"wrote {args.out}")
    if args.write_docs:
        write_docs(rows, ROOT / "docs" / "fidelity.md")
        console.print("rewrote the table in docs/fidelity.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
