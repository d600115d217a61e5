"""`ppo`: the shipped learned follower, a PPO policy run in plain numpy (no torch needed).

The checkpoint (`agents/checkpoints/ppo_follower.npz`) holds the MLP weights exported from a
stable-baselines3 PPO policy, the observation-normalisation statistics, the feature layout it
was trained on and a record of how it was produced (command, seed, git revision, wall time).
Actions are world velocity setpoints (action_type `velocity`): a setpoint a real Crazyflie
accepts (cflib send_velocity_world_setpoint), so the same policy can fly hardware. On an env
with the default `setpoint` actions it flies through agents.setpoint_adapter (the onboard PID's
position loop turned into the same velocity command), so `agents.make("ppo", make_env())` works.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import FloatArray, VectorController
from agents.ppo_features import FEATURE_DIM, FEATURES, features
from agents.setpoint_adapter import VelocityToSetpoint
from cdeform_env.common.atomic import atomic_path
from cdeform_env.common.errors import PolicyFileError

CHECKPOINT = Path(__file__).parent / "checkpoints" / "ppo_follower.npz"
FORMAT = "cdeform-ppo-v1"
_ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}


class NumpyPolicy:
    """A deterministic MLP policy with observation normalisation, loaded from a .npz file."""

    def __init__(self, arrays: dict[str, NDArray[np.float64]], meta: dict[str, Any]) -> None:
        self.meta = meta
        self.mean, self.var = arrays["obs_mean"], arrays["obs_var"]
        self.clip = float(meta.get("obs_clip", 10.0))
        self.eps = float(meta.get("obs_eps", 1e-8))
        self.layers = []
        k = 0
        while f"w{k}" in arrays:
            self.layers.append((arrays[f"w{k}"], arrays[f"b{k}"]))
            k += 1
        self.out = (arrays["w_out"], arrays["b_out"])
        self.act = _ACTIVATIONS[meta.get("activation", "tanh")]

    @classmethod
    def load(cls, path: str | Path) -> NumpyPolicy:
        """Read and check a policy file; PolicyFileError names the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise PolicyFileError(
                f"policy file {str(path)!r}: not found (train one with "
                "`python -m train.ppo` or pass policy_path=...)"
            )
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {
                    k: np.asarray(data[k], dtype=np.float64) for k in data.files if k != "meta_json"
                }
                meta = json.loads(str(data["meta_json"]))
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
            raise PolicyFileError(
                f"policy file {str(path)!r}: corrupt or not a cdeform policy "
                f"({type(exc).__name__}: {exc})"
            ) from None
        if meta.get("format") != FORMAT:
            raise PolicyFileError(
                f"policy file {str(path)!r}: format {meta.get('format')!r}, expected {FORMAT!r}"
            )
        expected = [list(f) for f in FEATURES]
        if meta.get("features") != expected:
            raise PolicyFileError(
                f"policy file {str(path)!r}: trained on features {meta.get('features')}, but this "
                f"version builds {expected} (a different observation layout): retrain it"
            )
        missing = [
            k for k in ("obs_mean", "obs_var", "w0", "b0", "w_out", "b_out") if k not in arrays
        ]
        if missing:
            raise PolicyFileError(f"policy file {str(path)!r}: missing arrays {missing}")
        if arrays["obs_mean"].shape != (FEATURE_DIM,) or arrays["w0"].shape[1] != FEATURE_DIM:
            raise PolicyFileError(
                f"policy file {str(path)!r}: input size "
                f"{arrays['w0'].shape[1]}, expected {FEATURE_DIM}"
            )
        return cls(arrays, meta)

    def __call__(self, feats: NDArray[np.floating]) -> FloatArray:
        """Deterministic actions (M, A) for features (M, D), clipped to [-1, 1]."""
        x = np.clip((feats - self.mean) / np.sqrt(self.var + self.eps), -self.clip, self.clip)
        for w, b in self.layers:
            x = self.act(x @ w.T + b)
        w, b = self.out
        return np.clip(x @ w.T + b, -1.0, 1.0)


def save_policy(
    path: str | Path, arrays: dict[str, NDArray[np.floating]], meta: dict[str, Any]
) -> Path:
    """Write a policy file atomically (temp file + rename): never a half-written checkpoint."""
    path = Path(path)
    meta = {"format": FORMAT, "features": [list(f) for f in FEATURES], **meta}
    with atomic_path(path, ".npz") as tmp:  # numpy would append .npz to any other suffix
        np.savez_compressed(
            tmp,
            meta_json=np.array(json.dumps(meta)),
            **{k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()},
        )
    return path


class PPOFollower(VectorController):
    """The learned follower: features from the observation -> numpy MLP -> velocity setpoint."""

    name = "ppo"
    supported_action_types = ("velocity", "setpoint")
    default_action_type = "velocity"

    def __init__(self, env: Any, policy_path: str | Path | None = None, **kw: Any) -> None:
        super().__init__(env, **kw)
        self.policy = NumpyPolicy.load(policy_path or CHECKPOINT)
        self.adapter = VelocityToSetpoint(env, self.n) if self.action_type == "setpoint" else None

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (and the adapter's copy of the firmware integrators)."""
        super().reset(seed)
        if self.adapter is not None:
            self.adapter.reset()

    def compute(self, obs: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
        """One batched forward pass for every live drone."""
        if self.adapter is None:
            return self.policy(features(obs, self.layout))
        # the policy sees its own last velocity action, as in training
        start = self.layout["last_action"].start
        own = np.concatenate([obs[:, :start], self.adapter.last[idx]], axis=1)
        layout = {**self.layout, "last_action": slice(start, start + 3)}
        velocity = self.policy(features(own, layout))
        return self.adapter.setpoints(velocity, obs[:, self.layout["pos"]], idx)
