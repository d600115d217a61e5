"""Train the learned follower: one PPO policy shared by all drones (PettingZoo->SuperSuit->SB3).

    python -m train.ppo --timesteps 2000000 --seed 0 --out runs/ppo
    python -m train.ppo --timesteps 20000 --n-copies 2 --out /tmp/ppo-smoke   # a smoke run
    python -m train.ppo --backend batched --n-copies 64 --out runs/ppo-batched  # batched physics

Each copy of RandomDeformationEnv (train/randomized.py) is one SuperSuit Markov vector env whose
sub-envs are its drones (a crash ends the team episode); copies with different team sizes are
concatenated, wrapped for SB3, monitored and normalised (VecNormalize; the statistics are saved
inside the exported policy). SuperSuit's SB3 wrapper has no seed(), so PPO is not given `seed=`:
torch/numpy are seeded here and every env copy carries its own seeded generator (reference §4).
Every --eval-every steps the current policy is exported and flown on the evaluation scenarios;
the scorecard (not the reward) picks the best policy, by the part of the leaderboard's ranking
rule (cdeform_env.leaderboard.ranking) that applies to one controller: fewest failed evaluation
scenarios (a collision or crash, or more than 5 % of samples outside delta), then the lowest
geometric mean of the rms tracking errors (the leaderboard's geometric-mean ratio to the best,
whose denominator is the same for every candidate flown on the same scenarios).

``--backend batched`` trains on the batched physics backend instead (train/batched_vec.py: all
teams in one numpy pass, no SuperSuit); evaluation flies on PyBullet either way.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cdeform_env.common import strict_json
from cdeform_env.common.atomic import atomic_copy
from train.curve import plot_training_curve

#: What each periodic evaluation logs (TensorBoard eval/*, the kept policy's meta, summary.json).
EVAL_KEYS = ("failed_entries", "geomean_rms_tracking_error")
EVAL_SCENARIOS = {
    "paper-3d-fast": ("paper-3d", {"duration": 8.0, "hold": 2.0}, {}),
    "paper-2d-fast": ("paper-2d", {"duration": 10.0, "hold": 2.0}, {"positioning": "lps"}),
}


def git_revision() -> str:
    """The current git commit (with -dirty when the tree has changes), or 'unknown'."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (rev or "unknown") + ("-dirty" if dirty else "")


def build_vec_env(
    n_copies: int,
    team_sizes: Sequence[int],
    seed: int,
    scenarios: list[str] | None = None,
    max_duration: float = 20.0,
) -> Any:
    """SuperSuit/SB3 vector env over n_copies RandomDeformationEnv teams (one sub-env per drone)."""
    from supersuit.vector import ConcatVecEnv, MarkovVectorEnv
    from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

    from train.randomized import RandomDeformationEnv

    def make(i: int) -> Any:
        def fn() -> Any:
            env = RandomDeformationEnv(
                team_sizes[i % len(team_sizes)],
                seed=seed * 1000 + i,
                scenarios=scenarios,
                max_duration=max_duration,
            )
            return MarkovVectorEnv(env, black_death=False)  # team episodes end on a crash

        return fn

    first = RandomDeformationEnv(team_sizes[0])
    venv = ConcatVecEnv(
        [make(i) for i in range(n_copies)],
        first.observation_space("cf1"),
        first.action_space("cf1"),
    )
    return SB3VecEnvWrapper(venv)


def export_policy(model: Any, vecnorm: Any, path: Path, meta: dict[str, Any]) -> Path:
    """Write the SB3 policy's deterministic MLP and VecNormalize stats as a numpy policy file."""
    from agents.ppo import save_policy

    state = {k: v.detach().cpu().numpy() for k, v in model.policy.state_dict().items()}
    arrays: dict[str, np.ndarray] = {}
    k = 0
    while f"mlp_extractor.policy_net.{2 * k}.weight" in state:
        arrays[f"w{k}"] = state[f"mlp_extractor.policy_net.{2 * k}.weight"]
        arrays[f"b{k}"] = state[f"mlp_extractor.policy_net.{2 * k}.bias"]
        k += 1
    arrays["w_out"], arrays["b_out"] = state["action_net.weight"], state["action_net.bias"]
    arrays["obs_mean"], arrays["obs_var"] = vecnorm.obs_rms.mean, vecnorm.obs_rms.var
    meta = {
        **meta,
        "activation": "tanh",
        "obs_clip": float(vecnorm.clip_obs),
        "obs_eps": float(vecnorm.epsilon),
        "action_type": "velocity",
    }
    return save_policy(path, arrays, meta)


def evaluate_policy_file(path: Path, seed: int = 0) -> dict[str, Any]:
    """Fly the evaluation scenarios with a policy file; scorecard per scenario and a sort key.

    The key is the one-controller part of the leaderboard's ranking rule
    (cdeform_env.leaderboard.ranking.score_key): failed scenarios, then the geometric mean of
    the rms tracking errors (lower is better).
    """
    from cdeform_env.flight.scorecard import scorecard
    from cdeform_env.leaderboard.ranking import score_key, summarize
    from cdeform_env.planner.scenario import load_scenario
    from cdeform_env.runs import fly_scenario

    results: dict[str, Any] = {}
    for name, (spec, overrides, env_opts) in EVAL_SCENARIOS.items():
        rec = fly_scenario(
            load_scenario(spec, **overrides),
            "ppo",
            seed=seed,
            env_options=env_opts,
            controller_kwargs={"policy_path": path},
        )
        results[name] = scorecard(rec)
    summary = summarize(results)
    failed_entries, geomean_rms = score_key(summary)
    return {
        "scenarios": results,
        "failed_entries": failed_entries,
        "failed": summary["failed"],
        "geomean_rms_tracking_error": summary["geomean_rms_tracking_error"],
        "key": [failed_entries, geomean_rms],
    }


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """Command-line options of the trainer."""
    p = argparse.ArgumentParser(prog="python -m train.ppo", description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=2_000_000, help="agent-steps to train")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-copies", type=int, default=4, help="parallel teams (env copies)")
    p.add_argument(
        "--team-sizes",
        default="8,4,6,10",
        help="drones per copy, cycled (with --scenarios: their size)",
    )
    p.add_argument(
        "--scenarios",
        default=None,
        help="comma-separated fixed scenarios instead of random deformations",
    )
    p.add_argument("--max-duration", type=float, default=20.0, help="longest random T (s)")
    p.add_argument(
        "--backend",
        choices=("pybullet", "batched"),
        default="pybullet",
        help="training physics: PyBullet env copies via SuperSuit, or the batched vector env "
        "(random deformations only)",
    )
    p.add_argument("--eval-every", type=int, default=200_000)
    p.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per sub-env")
    p.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help="minibatch size (default: a quarter of one rollout)",
    )
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--n-epochs", type=int, default=10)
    p.add_argument(
        "--log-std-init",
        type=float,
        default=-1.5,
        help="initial log std of the Gaussian policy (exploration noise)",
    )
    p.add_argument("--out", default="runs/ppo")
    p.add_argument(
        "--ship",
        action="store_true",
        help="copy the best policy to agents/checkpoints/ppo_follower.npz",
    )
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.timesteps <= 0 or args.n_copies <= 0 or args.eval_every <= 0:
        p.error("--timesteps, --n-copies and --eval-every must be positive")
    try:
        args.team_sizes = [int(x) for x in args.team_sizes.split(",")]
    except ValueError:
        p.error(f"--team-sizes: got {args.team_sizes!r}, expected comma-separated integers")
    if not all(1 <= n <= 64 for n in args.team_sizes):
        p.error(f"--team-sizes: got {args.team_sizes}, expected sizes in 1..64")
    return args


def train(args: argparse.Namespace, argv: Sequence[str]) -> dict[str, Any]:
    """Run PPO with periodic scorecard evaluation; returns the summary written to summary.json."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(1)  # small nets on 2 cores: 1 thread is ~5x faster (reference §4)
    set_random_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = args.scenarios.split(",") if args.scenarios else None
    if args.backend == "batched":
        if scenarios:
            raise SystemExit("--backend batched trains on random deformations: drop --scenarios")
        from train.batched_vec import build_batched_vec_env

        venv = build_batched_vec_env(args.n_copies, args.team_sizes, args.seed, args.max_duration)
    else:
        venv = build_vec_env(
            args.n_copies, args.team_sizes, args.seed, scenarios, args.max_duration
        )
    venv = VecMonitor(venv)
    gamma = 0.98
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=gamma)
    venv.seed = lambda seed=None: [seed]  # SuperSuit's wrapper has none; PPO is not seeded via it
    batch = args.batch_size or max(64, args.n_steps * venv.num_envs // 4)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=batch,
        n_epochs=args.n_epochs,
        learning_rate=args.lr,
        gamma=gamma,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        max_grad_norm=0.5,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64], "log_std_init": args.log_std_init},
        tensorboard_log=str(out / "tb"),
        verbose=0,
    )
    command = "python -m train.ppo " + " ".join(shlex.quote(a) for a in argv)
    base_meta = {
        "command": command,
        "seed": args.seed,
        "git_revision": git_revision(),
        "team_sizes": args.team_sizes,
        "n_copies": args.n_copies,
        "backend": args.backend,
        "scenarios": scenarios or "random deformations",
        "sb3": __import__("stable_baselines3").__version__,
    }
    history: list[dict[str, Any]] = []
    best: dict[str, Any] = {}
    start = time.time()

    class EvalCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval = args.eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            meta = {
                **base_meta,
                "timesteps": int(self.num_timesteps),
                "wall_time_s": round(time.time() - start, 1),
            }
            cand = export_policy(self.model, venv, out / "last.npz", meta)
            result = evaluate_policy_file(cand, seed=args.seed)
            buf = self.model.ep_info_buffer
            rew = float(np.mean([e["r"] for e in buf])) if buf else None
            per_step = (
                float(np.sum([e["r"] for e in buf]) / np.sum([e["l"] for e in buf]))
                if buf
                else None
            )
            history.append(
                {
                    "timesteps": int(self.num_timesteps),
                    "wall_time_s": meta["wall_time_s"],
                    "ep_rew_mean": rew,
                    "ep_rew_per_step": per_step,
                    "eval": result,
                }
            )
            for key in EVAL_KEYS:
                if result[key] is not None:
                    self.logger.record(f"eval/{key}", result[key])
            if not best or result["key"] < best["key"]:
                best.update(result, timesteps=int(self.num_timesteps))
                export_policy(
                    self.model,
                    venv,
                    out / "best.npz",
                    {
                        **meta,
                        "eval": {k: result[k] for k in EVAL_KEYS},
                    },
                )
            (out / "history.json").write_text(strict_json.dumps(history, indent=1))
            gm = result["geomean_rms_tracking_error"]
            print(
                f"[eval] {self.num_timesteps} steps, {meta['wall_time_s']:.0f} s: "
                f"geo-mean rms {'n/a' if gm is None else f'{100 * gm:.2f} cm'}, "
                f"failed {result['failed_entries']} {result['failed'] or ''}",
                flush=True,
            )

    callback = EvalCallback()
    model.learn(
        total_timesteps=args.timesteps, callback=callback, progress_bar=not args.no_progress
    )
    if not history or history[-1]["timesteps"] != model.num_timesteps:
        callback.evaluate()
    venv.close()
    wall = time.time() - start
    plot_training_curve(history, out / "training_curve.png", EVAL_SCENARIOS, best.get("timesteps"))
    summary = {
        "command": command,
        "wall_time_s": round(wall, 1),
        "timesteps": model.num_timesteps,
        "best": {k: best[k] for k in ("timesteps", *EVAL_KEYS)},
        "best_policy": str(out / "best.npz"),
        "training_curve": str(out / "training_curve.png"),
    }
    if args.ship:
        summary["shipped"] = str(ship_policy(out, summary))
    (out / "summary.json").write_text(strict_json.dumps(summary, indent=2))
    return summary


def ship_policy(out: Path, summary: dict[str, Any]) -> Path:
    """Install the run's kept policy as agents' checkpoint, with the whole run's record.

    The kept policy's own `timesteps`/`wall_time_s` (when it was exported) become
    `selected_at_*`; the run's totals take their place. Curve and history are copied beside it.
    """
    import torch

    from agents.ppo import CHECKPOINT, save_policy

    with np.load(out / "best.npz") as data:
        arrays = {k: data[k] for k in data.files if k != "meta_json"}
        meta = json.loads(str(data["meta_json"]))
    for key in ("format", "features"):  # save_policy writes the current ones
        meta.pop(key, None)
    meta["selected_at_timesteps"] = meta.pop("timesteps")
    meta["selected_at_wall_time_s"] = meta.pop("wall_time_s")
    meta.update(
        timesteps=summary["timesteps"],
        wall_time_s=summary["wall_time_s"],
        machine=f"{os.cpu_count()}-core CPU, torch {torch.__version__}, 1 torch thread",
        selection="best periodic scorecard on train.ppo EVAL_SCENARIOS "
        "(failed scenarios, then geometric-mean rms: leaderboard.ranking.score_key)",
    )
    path = save_policy(CHECKPOINT, arrays, meta)
    atomic_copy(out / "training_curve.png", CHECKPOINT.with_name("ppo_training_curve.png"))
    atomic_copy(out / "history.json", CHECKPOINT.with_name("ppo_training_history.json"))
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `python -m train.ppo` and `cdeform train`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse_args(argv)
    summary = train(args, argv)
    print(strict_json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
