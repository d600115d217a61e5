"""Training-speed benchmark: agent-steps/s of the PyBullet env against the batched vector env,
and the wall time of training the follower on each backend, in one run.

    python bench/train_speed.py                 # throughput at 16 x 8 and 1,024 agents + training
    python bench/train_speed.py --quick         # smoke run: short, no training
    python bench/train_speed.py --no-train      # throughput only

Throughput: the baseline follower (``mellinger``: the reference streamed as a full-state setpoint
to the onboard Mellinger controller, the default ``crazyflie`` profile: onboard estimator with
mocap, motor lag, drag, ground effect, downwash, unit spread, disturbance) flies ``grid-8`` teams:

- PyBullet: ``copies`` separate CdeformParallelEnv copies (one PyBullet client each), stepped one
  after the other as a vector env of copies steps them, the follower acting per copy;
- batched: one :class:`~cdeform_env.flight.env.vector.BatchedVectorEnv` of ``copies`` teams, the
  same follower acting on all M slots in one pass.

Goals (issue 13): >= 10x at 16 copies x 8 drones, >= 30x at 1,024 agents (128 x 8). Each figure is
the best of ``--repeats`` runs, the two backends interleaved so both see the machine's load
alike; agent-steps per CPU second of the process are reported beside the wall-clock figures
(on a machine shared with other work they move less). Training: ``train.ppo`` with ``--backend
pybullet`` (4 copies of 8, rollouts of 256) and ``--backend batched`` (32 teams of 8, rollouts
of 32: the same 8,192 samples per PPO update) on the same agent-step budget; the wall time and
the scorecard each reaches are reported (the trainer's own evaluation, flown on PyBullet for
both), and the batched-trained policy is flown on both backends. Writes a table to stdout and
JSON to bench/results/train_speed.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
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
from rich.table import Table  # noqa: E402

import agents  # noqa: E402
import cdeform_env  # noqa: E402
from cdeform_env.common.atomic import atomic_write_text  # noqa: E402
from cdeform_env.flight.env.vector import BatchedVectorEnv  # noqa: E402

GOALS = {"ratio_16x8": 10.0, "ratio_1024": 30.0}
SCENARIO, TEAM, FOLLOWER = "grid-8", 8, "mellinger"


class PybulletCopies:
    """``copies`` PyBullet envs of one team each, stepped in turn (a vector env of copies)."""

    def __init__(self, copies: int) -> None:
        self.envs = [cdeform_env.make_env(SCENARIO) for _ in range(copies)]
        self.ctrls = [agents.make(FOLLOWER, env) for env in self.envs]
        self.agents = copies * TEAM

    def run(self, steps: int) -> tuple[float, float]:
        """Agent-steps per wall and per CPU second of ``steps`` control steps of every copy
        (from a fresh reset)."""
        obs = []
        for i, (env, ctrl) in enumerate(zip(self.envs, self.ctrls, strict=True)):
            o, _ = env.reset(seed=i)
            ctrl.reset(seed=i)
            obs.append(o)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            for i, (env, ctrl) in enumerate(zip(self.envs, self.ctrls, strict=True)):
                obs[i], *_ = env.step(ctrl.act(obs[i]))
        done = self.agents * steps
        rates = (done / (time.perf_counter() - t0), done / (time.process_time() - c0))
        assert all(len(env.agents) == TEAM for env in self.envs), "a drone ended: invalid"
        return rates

    def close(self) -> None:
        for env in self.envs:
            env.close()


class BatchedTeams:
    """One batched vector env of ``copies`` teams and the follower over all its slots."""

    def __init__(self, copies: int) -> None:
        self.venv = BatchedVectorEnv(SCENARIO, copies)
        self.ctrl = agents.make(FOLLOWER, self.venv.controller_env())
        self.idx = np.arange(self.venv.num_envs)
        self.agents = self.venv.num_envs

    def run(self, steps: int) -> tuple[float, float]:
        """Agent-steps per wall and per CPU second of ``steps`` control steps of every team
        (from a fresh reset)."""
        obs, _ = self.venv.reset(seed=0)
        self.ctrl.reset(seed=0)
        high = self.ctrl.high
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            act = np.clip(self.ctrl.compute(obs.astype(np.float64), self.idx), -high, high)
            obs, _, term, trunc, _ = self.venv.step(act)
        done = self.agents * steps
        rates = (done / (time.perf_counter() - t0), done / (time.process_time() - c0))
        assert not term.any() and not trunc.any(), "a team ended: invalid"
        return rates

    def close(self) -> None:
        self.venv.close()


def throughput(copies: int, steps: int, repeats: int) -> dict[str, Any]:
    """Best-of-``repeats`` agent-steps/s (wall and CPU time) of both backends at ``copies``
    teams, the runs interleaved."""
    pyb, bat = PybulletCopies(copies), BatchedTeams(copies)
    best = {k: [0.0, 0.0] for k in ("pybullet", "batched")}
    try:
        for _ in range(repeats):
            for name, runner, n in (("pybullet", pyb, max(4, steps // 5)), ("batched", bat, steps)):
                rates = runner.run(n)
                best[name] = [max(a, b) for a, b in zip(best[name], rates, strict=True)]
    finally:
        pyb.close()
        bat.close()
    return {
        "copies": copies,
        "agents": copies * TEAM,
        "pybullet_agent_steps_per_s": best["pybullet"][0],
        "batched_agent_steps_per_s": best["batched"][0],
        "ratio": best["batched"][0] / best["pybullet"][0],
        "pybullet_agent_steps_per_cpu_s": best["pybullet"][1],
        "batched_agent_steps_per_cpu_s": best["batched"][1],
        "cpu_ratio": best["batched"][1] / best["pybullet"][1],
    }


#: backend -> (teams of 8, rollout steps per slot): the same 8,192 samples per PPO update
TRAIN_LAYOUT = {"pybullet": (4, 256), "batched": (32, 32)}


def train_run(backend: str, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """``python -m train.ppo --backend BACKEND`` with the benchmark's budget; its summary."""
    copies, n_steps = TRAIN_LAYOUT[backend]
    cmd = [sys.executable, "-m", "train.ppo", "--backend", backend]
    cmd += ["--timesteps", str(args.train_steps), "--eval-every", str(args.train_steps // 2)]
    cmd += ["--n-copies", str(copies), "--n-steps", str(n_steps), "--batch-size", "2048"]
    cmd += ["--team-sizes", "8", "--seed", "0", "--no-progress", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    history = json.loads((out / "history.json").read_text())
    return {
        "backend": backend,
        "command": "python " + " ".join(cmd[1:-1]) + " OUT",
        "process_wall_s": wall,
        "train_wall_s": summary["wall_time_s"],
        "timesteps": summary["timesteps"],
        "best": summary["best"],
        "evals": [
            {
                "timesteps": h["timesteps"],
                "wall_time_s": h["wall_time_s"],
                "failed_entries": h["eval"]["failed_entries"],
                "geomean_rms_tracking_error": h["eval"]["geomean_rms_tracking_error"],
            }
            for h in history
        ],
        "policy": str(out / "best.npz"),
    }


def transfer(policy: str) -> dict[str, Any]:
    """The trainer's evaluation scorecard of ``policy`` flown on PyBullet and on the batched
    backend (issue 13: a batched-trained policy flies on PyBullet within 20 %)."""
    from cdeform_env.flight.scorecard import scorecard
    from cdeform_env.leaderboard.ranking import summarize
    from cdeform_env.planner.scenario import load_scenario
    from cdeform_env.runs import fly_scenario
    from train.ppo import EVAL_SCENARIOS

    out: dict[str, Any] = {}
    for physics in ("pybullet", "batched"):
        cards = {}
        for name, (spec, overrides, env_opts) in EVAL_SCENARIOS.items():
            rec = fly_scenario(
                load_scenario(spec, **overrides),
                "ppo",
                seed=0,
                env_options={**env_opts, "physics": physics},
                controller_kwargs={"policy_path": policy},
            )
            cards[name] = scorecard(rec)
        summary = summarize(cards)
        out[physics] = {
            "rms_tracking_error": {k: c["rms_tracking_error"] for k, c in cards.items()},
            "failed_entries": summary["failed_entries"],
            "geomean_rms_tracking_error": summary["geomean_rms_tracking_error"],
        }
    gm = {k: out[k]["geomean_rms_tracking_error"] for k in ("pybullet", "batched")}
    out["pybullet_over_batched"] = gm["pybullet"] / gm["batched"]
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; returns 0 (goals are reported, not enforced)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short smoke run, no training")
    ap.add_argument("--no-train", action="store_true", help="throughput only")
    ap.add_argument("--steps", type=int, default=100, help="timed control steps (batched)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--train-steps", type=int, default=200_000, help="agent-steps per training")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "train_speed.json"))
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.repeats, args.no_train = 10, 1, True
    import torch

    torch.set_num_threads(1)
    load0 = os.getloadavg()
    rows = [throughput(c, args.steps, args.repeats) for c in (16, 128)]
    training: list[dict[str, Any]] = []
    flown: dict[str, Any] = {}
    if not args.no_train:
        with tempfile.TemporaryDirectory(prefix="cdeform-train-speed-") as tmp:
            for backend in ("pybullet", "batched"):
                training.append(train_run(backend, args, Path(tmp) / backend))
            flown = transfer(training[-1]["policy"])
    load1 = os.getloadavg()
    console = Console(width=150)
    table = Table(
        title=f"agent-steps/s, {FOLLOWER} follower on {SCENARIO} teams (crazyflie profile)"
    )
    cols = ("teams x drones", "PyBullet", "batched", "ratio", "per CPU s: PyBullet", "batched")
    for col in (*cols, "ratio", "goal"):
        table.add_column(col, justify="right")
    for r, goal in zip(rows, (GOALS["ratio_16x8"], GOALS["ratio_1024"]), strict=True):
        table.add_row(
            f"{r['copies']} x {TEAM}",
            f"{r['pybullet_agent_steps_per_s']:,.0f}",
            f"{r['batched_agent_steps_per_s']:,.0f}",
            f"{r['ratio']:.1f}x",
            f"{r['pybullet_agent_steps_per_cpu_s']:,.0f}",
            f"{r['batched_agent_steps_per_cpu_s']:,.0f}",
            f"{r['cpu_ratio']:.1f}x",
            f">= {goal:.0f}x: wall "
            + ("met" if r["ratio"] >= goal else "NOT met")
            + ", CPU "
            + ("met" if r["cpu_ratio"] >= goal else "NOT met"),
        )
    console.print(table)
    if training:
        tt = Table(title=f"training {args.train_steps:,} agent-steps (8,192 samples per update)")
        for col in ("backend", "teams x rollout", "wall s", "failed eval entries", "geo-mean rms"):
            tt.add_column(col, justify="right")
        for t in training:
            gm = t["best"].get("geomean_rms_tracking_error")
            copies, n_steps = TRAIN_LAYOUT[t["backend"]]
            tt.add_row(
                t["backend"],
                f"{copies} x 8, {n_steps}",
                f"{t['train_wall_s']:.0f}",
                str(t["best"].get("failed_entries")),
                "n/a" if gm is None else f"{100 * gm:.2f} cm",
            )
        console.print(tt)
        console.print(
            "batched-trained policy on the evaluation scenarios: geo-mean rms "
            f"{100 * flown['pybullet']['geomean_rms_tracking_error']:.2f} cm on PyBullet, "
            f"{100 * flown['batched']['geomean_rms_tracking_error']:.2f} cm on the batched "
            f"backend (ratio {flown['pybullet_over_batched']:.3f}; goal within 20 %)"
        )
    console.print(f"load average (1, 5, 15 min): before {load0}, after {load1}")
    result = {
        "benchmark": "train_speed",
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "command": "python bench/train_speed.py " + " ".join(argv or sys.argv[1:]),
        "settings": {
            "scenario": SCENARIO,
            "follower": FOLLOWER,
            "profile": "crazyflie",
            "steps": args.steps,
            "repeats": args.repeats,
        },
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_before": load0,
            "load_after": load1,
        },
        "goals": GOALS,
        "throughput": rows,
        "training": training,
        "transfer": flown,
    }
    if not args.quick:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
