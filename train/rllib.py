"""Train the learned follower with RLlib: multi-agent PPO, one module shared by every drone.

    python -m train.rllib --iterations 300 --num-env-runners 2 --out runs/rllib
    python -m train.rllib --address auto --num-env-runners 32 ...   # on a running Ray cluster
    cdeform train --engine rllib --iterations 2 --out /tmp/rllib-smoke   # a smoke run

The env is the SB3 trainer's (train/randomized.py: a fresh random safe deformation every episode,
a crash ends the team episode), seen by RLlib as a MultiAgentEnv whose drones all map to the one
RLModule "shared" (team sizes cycle over the env runners). The module is an MLP (tanh, like
train.ppo's) on the learned follower's features divided by fixed scales (FEATURE_SCALES, clipped
at +-10): a normalisation the numpy policy file stores as its obs_mean/obs_var, so the export
computes exactly what the module does. RLlib's own results go to TensorBoard (out/tb), the
algorithm to a checkpoint (out/checkpoint), and every --eval-every iterations the module is
exported into agents/ppo.py's policy format and flown on train.ppo's evaluation scenarios; the
scorecard keeps the best (out/best.npz), which `agents.make("ppo", env, policy_path=...)` flies
and `cdeform leaderboard --controllers ppo` ranks (through its policy_path).

Needs the [ray] and [train] extras: ray[tune] 2.61 + RLlib's own dependencies, not ray[rllib],
which pins gymnasium 1.2.2 (docs/ray.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from ray.rllib.env.multi_agent_env import MultiAgentEnv

from agents.ppo_features import FEATURE_DIM, FEATURES
from cdeform_env.common import strict_json
from cdeform_env.common.atomic import atomic_write_text
from train.common import EVAL_KEYS, keep_if_better, parse_team_sizes, run_meta
from train.curve import plot_training_curve
from train.ppo import EVAL_SCENARIOS, evaluate_policy_file, ship_policy
from train.randomized import RandomDeformationEnv

ENV_NAME = "cdeform_random_deformation"
MODULE_ID = "shared"
#: Typical magnitude of each feature group (m, m/s, m/s^2, rad, action units): features / scale.
FEATURE_SCALES = {
    "pos_error": 0.05,
    "ref_vel": 0.5,
    "vel_error": 0.2,
    "ref_acc": 0.5,
    "rpy": 0.1,
    "last_action": 0.5,
}
OBS_CLIP = 10.0
OBS_EPS = 1e-12
SCALE = np.concatenate([np.full(size, FEATURE_SCALES[name]) for name, size in FEATURES])


class TeamEnv(MultiAgentEnv):
    """The drones of one RandomDeformationEnv as RLlib agents, scaled features as observations.

    The episode is over ("__all__") when no drone is left flying: RLlib's own
    ParallelPettingZooEnv wrapper ends it only when all are terminated or all are truncated, but
    a crash ends the team with one terminated and the others truncated. Infos keep the numeric
    tracking error only.
    """

    def __init__(self, config: Mapping[str, Any]) -> None:
        super().__init__()
        sizes = list(config.get("team_sizes", [4]))
        index = getattr(config, "worker_index", 0) * 1000 + getattr(config, "vector_index", 0)
        self.team = RandomDeformationEnv(
            sizes[getattr(config, "worker_index", 0) % len(sizes)],
            seed=int(config.get("seed", 0)) * 100_003 + index,
            max_duration=float(config.get("max_duration", 20.0)),
        )
        self.possible_agents = list(self.team.possible_agents)
        self.agents = []
        shape = self.team.observation_space("cf1").shape
        obs_space = spaces.Box(-OBS_CLIP, OBS_CLIP, shape, np.float32)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: self.team.action_space(a) for a in self.possible_agents}

    @staticmethod
    def _obs(obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            a: np.clip(o / SCALE, -OBS_CLIP, OBS_CLIP).astype(np.float32) for a, o in obs.items()
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """A new random deformation (seeded from the env's generator unless seed is given)."""
        obs, _ = self.team.reset(seed=seed, options=options)
        self.agents = list(self.team.agents)
        return self._obs(obs), {}

    def step(self, actions: Mapping[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        """Step the team; "__all__" once no drone is left."""
        obs, rew, term, trunc, info = self.team.step(dict(actions))
        self.agents = list(self.team.agents)
        terms: dict[str, bool] = {a: bool(v) for a, v in term.items()}
        truncs: dict[str, bool] = {a: bool(v) for a, v in trunc.items()}
        over = not self.agents
        terms["__all__"] = over and all(term.values())
        truncs["__all__"] = over and not terms["__all__"]
        rewards = {a: float(r) for a, r in rew.items()}
        infos = {
            a: {"tracking_error": float(info.get(a, {}).get("tracking_error") or 0.0)} for a in obs
        }
        return self._obs(obs), rewards, terms, truncs, infos

    def close(self) -> None:
        """Free the team's physics client."""
        self.team.close()


def build_config(args: argparse.Namespace) -> Any:
    """The PPOConfig: one shared module, env runners, batch sizes, network."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, TeamEnv)
    return (
        PPOConfig()
        .environment(
            ENV_NAME,
            env_config={
                "team_sizes": args.team_sizes,
                "seed": args.seed,
                "max_duration": args.max_duration,
            },
            clip_actions=True,
        )
        .framework("torch")
        .env_runners(
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=1,
            rollout_fragment_length="auto",
            num_cpus_per_env_runner=1,
        )
        .learners(num_learners=0)
        .multi_agent(
            policies={MODULE_ID},
            policy_mapping_fn=lambda agent_id, episode, **kw: MODULE_ID,
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    MODULE_ID: RLModuleSpec(
                        model_config={
                            "fcnet_hiddens": [64, 64],
                            "fcnet_activation": "tanh",
                            "vf_share_layers": False,
                            "head_fcnet_hiddens": [],
                            "free_log_std": True,
                            "log_std_clip_param": 20.0,
                        }
                    )
                }
            )
        )
        .training(
            train_batch_size_per_learner=args.train_batch,
            minibatch_size=args.minibatch,
            num_epochs=args.num_epochs,
            lr=args.lr,
            gamma=0.98,
            lambda_=0.95,
            clip_param=0.2,
            entropy_coeff=0.0,
            grad_clip=0.5,
        )
        .debugging(seed=args.seed, log_level="WARN")
        .reporting(metrics_num_episodes_for_smoothing=20)
    )


def module_arrays(module: Any) -> dict[str, np.ndarray]:
    """The shared module's deterministic policy as agents/ppo.py arrays (w0, b0, ..., w_out).

    RLlib's PPO module: actor encoder MLP (Linear + tanh) then a Linear pi head whose outputs
    are the Gaussian's mean (free_log_std: the log std is a separate parameter, not exported).
    """
    import torch

    def linears(part: Any) -> list[Any]:
        return [m for m in part.modules() if isinstance(m, torch.nn.Linear)]

    encoder = module.encoder.actor_encoder if hasattr(module.encoder, "actor_encoder") else None
    if encoder is None:
        raise TypeError(f"expected a PPO module with a separate actor encoder, got {module!r}")
    hidden = linears(encoder)
    head = linears(module.pi)
    if len(head) != 1:
        raise TypeError(f"expected a one-layer pi head (head_fcnet_hiddens=[]), got {len(head)}")
    arrays: dict[str, np.ndarray] = {}
    for k, layer in enumerate(hidden):
        arrays[f"w{k}"] = layer.weight.detach().cpu().numpy()
        arrays[f"b{k}"] = layer.bias.detach().cpu().numpy()
    act_dim = module.action_space.shape[0]
    arrays["w_out"] = head[0].weight.detach().cpu().numpy()[:act_dim]
    arrays["b_out"] = head[0].bias.detach().cpu().numpy()[:act_dim]
    # the numpy policy computes clip((f - mean) / sqrt(var + eps)): f / SCALE clipped, to a
    # relative 2e-10 (the loader wants eps > 0; 1e-12 beside the smallest var, 0.05^2)
    arrays["obs_mean"] = np.zeros(FEATURE_DIM)
    arrays["obs_var"] = SCALE**2
    return arrays


def export_module(module: Any, path: Path, meta: dict[str, Any]) -> Path:
    """Write the shared RLlib module as a numpy policy file of agents/ppo.py (atomically)."""
    from agents.ppo import save_policy

    meta = {
        **meta,
        "activation": "tanh",
        "obs_clip": OBS_CLIP,
        "obs_eps": OBS_EPS,
        "action_type": "velocity",
        "trainer": "rllib",
    }
    return save_policy(path, module_arrays(module), meta)


def _scalars(result: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """The numeric leaves of an RLlib result dict, as 'a/b/c' -> float."""
    out: dict[str, float] = {}
    for key, value in result.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_scalars(value, name + "/"))
        elif isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, bool
        ):
            if np.isfinite(value):
                out[name] = float(value)
    return out


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """Command-line options of the RLlib trainer."""
    p = argparse.ArgumentParser(prog="python -m train.rllib", description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=300, help="RLlib training iterations")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-env-runners", type=int, default=2, help="Ray actors sampling the env")
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join ('auto', host:port); default: a new local Ray instance",
    )
    p.add_argument("--team-sizes", default="8,4,6,10", help="drones per env runner, cycled")
    p.add_argument("--max-duration", type=float, default=20.0, help="longest random T (s)")
    p.add_argument("--train-batch", type=int, default=4000, help="env steps per iteration")
    p.add_argument("--minibatch", type=int, default=512)
    p.add_argument("--num-epochs", type=int, default=10)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument(
        "--eval-every", type=int, default=25, help="iterations between exports + evaluations"
    )
    p.add_argument("--out", default="runs/rllib")
    p.add_argument(
        "--ship",
        action="store_true",
        help="copy the best policy to agents/checkpoints/ppo_follower.npz (the `ppo` controller)",
    )
    args = p.parse_args(argv)
    for name in ("iterations", "train_batch", "minibatch", "num_epochs", "eval_every"):
        if getattr(args, name) <= 0:
            p.error(f"--{name.replace('_', '-')}: got {getattr(args, name)}, expected > 0")
    if args.num_env_runners < 0:
        p.error(f"--num-env-runners: got {args.num_env_runners}, expected >= 0")
    args.team_sizes = parse_team_sizes(p, args.team_sizes)
    return args


def train(args: argparse.Namespace, argv: Sequence[str]) -> dict[str, Any]:
    """Run RLlib PPO with periodic export + scorecard evaluation; returns summary.json's content."""
    import ray
    import torch
    from torch.utils.tensorboard import SummaryWriter

    torch.set_num_threads(1)  # small nets on 2 cores (reference §4)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = not ray.is_initialized()
    if started:
        init: dict[str, Any] = {"log_to_driver": False, "logging_level": "WARNING"}
        if args.address:
            ray.init(address=args.address, **init)
        else:
            ray.init(
                num_cpus=args.num_env_runners + 1,
                object_store_memory=256 * 1024**2,
                include_dashboard=False,
                **init,
            )
    base_meta = {
        **run_meta("train.rllib", argv, args.seed, args.team_sizes),
        "num_env_runners": args.num_env_runners,
        "scenarios": "random deformations",
        "ray": ray.__version__,
    }
    writer = SummaryWriter(str(out / "tb"))
    history: list[dict[str, Any]] = []
    best: dict[str, Any] = {}
    start = time.time()
    algo = build_config(args).build_algo()
    try:
        steps = 0
        for it in range(1, args.iterations + 1):
            result = algo.train()
            flat = _scalars(result)
            # agent-steps, the unit of train.ppo's timesteps (every drone's step is a sample)
            steps = int(flat.get(f"env_runners/num_module_steps_sampled_lifetime/{MODULE_ID}", 0))
            for name, value in flat.items():
                if name.startswith(("env_runners/", "learners/", "timers/")):
                    writer.add_scalar(name, value, steps)
            if it % args.eval_every == 0 or it == args.iterations:
                meta = {
                    **base_meta,
                    "iterations": it,
                    "timesteps": steps,
                    "wall_time_s": round(time.time() - start, 1),
                }
                cand = export_module(algo.get_module(MODULE_ID), out / "last.npz", meta)
                ev = evaluate_policy_file(cand, seed=args.seed)
                history.append(
                    {
                        "iterations": it,
                        "timesteps": steps,
                        "wall_time_s": meta["wall_time_s"],
                        "ep_rew_mean": flat.get("env_runners/episode_return_mean"),
                        "eval": ev,
                    }
                )
                for key in EVAL_KEYS:
                    if ev[key] is not None:
                        writer.add_scalar(f"eval/{key}", ev[key], steps)
                if keep_if_better(best, ev, iterations=it, timesteps=steps):
                    export_module(
                        algo.get_module(MODULE_ID),
                        out / "best.npz",
                        {**meta, "eval": {k: ev[k] for k in EVAL_KEYS}},
                    )
                atomic_write_text(out / "history.json", strict_json.dumps(history, indent=1))
                gm = ev["geomean_rms_tracking_error"]
                print(
                    f"[eval] iteration {it}, {steps} env steps, {meta['wall_time_s']:.0f} s: "
                    f"geo-mean rms {'n/a' if gm is None else f'{100 * gm:.2f} cm'}, "
                    f"failed {ev['failed_entries']} {ev['failed'] or ''}",
                    flush=True,
                )
        checkpoint = algo.save_to_path(str((out / "checkpoint").resolve()))
    finally:
        writer.close()
        algo.stop()
        if started:
            ray.shutdown()
    plot_training_curve(
        history, out / "training_curve.png", EVAL_SCENARIOS, best.get("timesteps"), "RLlib PPO"
    )
    summary = {
        "command": base_meta["command"],
        "wall_time_s": round(time.time() - start, 1),
        "iterations": args.iterations,
        "timesteps": steps,
        "best": {k: best[k] for k in ("iterations", "timesteps", *EVAL_KEYS)},
        "best_policy": str(out / "best.npz"),
        "last_policy": str(out / "last.npz"),
        "checkpoint": str(checkpoint),
        "tensorboard": str(out / "tb"),
        "training_curve": str(out / "training_curve.png"),
    }
    if args.ship:
        summary["shipped"] = str(ship_policy(out, summary))
    atomic_write_text(out / "summary.json", strict_json.dumps(summary, indent=2))
    return summary


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `python -m train.rllib` and `cdeform train --engine rllib`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    summary = train(parse_args(argv), argv)
    print(strict_json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
