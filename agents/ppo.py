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

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import FloatArray, VectorController
from agents.policy_file import check_mlp_layout, read_policy_npz, write_policy_npz
from agents.ppo_features import FEATURE_DIM, FEATURES, features
from agents.setpoint_adapter import VelocityToSetpoint
from cdeform_env.common.errors import PolicyFileError, excerpt

CHECKPOINT = Path(__file__).parent / "checkpoints" / "ppo_follower.npz"
FORMAT = "cdeform-ppo-v1"
_ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}
#: The policy's output: a world velocity setpoint (action_type ``velocity``).
ACTION_DIM = 3
_MEMBER = re.compile(r"(obs_mean|obs_var|w_out|b_out|[wb]\d{1,2})")


def _is_policy_member(name: str) -> bool:
    """True for the members of an MLP policy (the only ones the loader reads)."""
    return _MEMBER.fullmatch(name) is not None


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
        """Read and check a policy file; PolicyFileError names the file and the field.

        Only the members of an MLP are read (agents.policy_file: sizes and headers checked
        before reading), and every shape, dtype, value and metadata entry is checked here, so a
        bad file fails at load time rather than at the first act().
        """
        path = Path(path)
        arrays, meta = read_policy_npz(path, _is_policy_member)
        if meta.get("format") != FORMAT:
            raise PolicyFileError(
                f"policy file {str(path)!r}: format {excerpt(meta.get('format'))}, expected "
                f"{FORMAT!r}",
                field="format",
            )
        expected = [list(f) for f in FEATURES]
        if meta.get("features") != expected:
            raise PolicyFileError(
                f"policy file {str(path)!r}: trained on features {excerpt(meta.get('features'))}, "
                f"but this version builds {expected} (a different observation layout): retrain it",
                field="features",
            )
        activation = meta.get("activation", "tanh")
        if not isinstance(activation, str) or activation not in _ACTIVATIONS:
            raise PolicyFileError(
                f"policy file {str(path)!r}: activation: got {excerpt(activation)}, expected one "
                f"of {sorted(_ACTIVATIONS)}",
                field="activation",
            )
        for key, default in (("obs_clip", 10.0), ("obs_eps", 1e-8)):
            value = meta.get(key, default)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise PolicyFileError(
                    f"policy file {str(path)!r}: {key}: got {excerpt(value)}, expected a finite "
                    "positive number",
                    field=key,
                )
        check_mlp_layout(path, arrays, FEATURE_DIM, ACTION_DIM)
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
    """Write a policy file atomically with this follower's format and layout in its metadata."""
    return write_policy_npz(
        path, arrays, {"format": FORMAT, "features": [list(f) for f in FEATURES], **meta}
    )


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
