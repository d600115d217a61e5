"""`deepset`: a learned residual on the firmware setpoint that sees its neighbours (numpy only).

Each drone streams its reference to the onboard Mellinger controller, as `mellinger` does, plus
a bounded learned correction (agents.deepset_features: a position offset and an acceleration
feed-forward) computed by one policy shared by every drone from its own tracking features and
a permutation-invariant deep set over its k nearest neighbours' relative positions and
velocities (Neural-Swarm's idea, Shi et al., ICRA 2020: a shared network per neighbour, summed).
The checkpoint `agents/checkpoints/deepset_follower.npz` holds the weights exported from an SB3
PPO policy (train/deepset.py) and the record of its training; inference needs no torch.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import FloatArray, VectorController
from agents.deepset_features import (
    ACTION_DIM,
    NEIGHBOR_DIM,
    OWN_DIM,
    OWN_FEATURES,
    RES_ACC,
    RES_POS,
    FeatureState,
    residual_setpoints,
    split_flat,
)
from cdeform_env.common.atomic import atomic_path
from cdeform_env.common.errors import PolicyFileError

CHECKPOINT = Path(__file__).parent / "checkpoints" / "deepset_follower.npz"
FORMAT = "cdeform-deepset-v1"
_REQUIRED = ("phi_w0", "phi_b0", "phi_w1", "phi_b1", "w0", "b0", "w_out", "b_out")


def layout_meta() -> dict[str, Any]:
    """What a policy file must have been trained on (checked when it is loaded)."""
    return {
        "own_features": [[n, s, sc] for n, s, sc in OWN_FEATURES],
        "neighbor_dim": NEIGHBOR_DIM,
        "action_dim": ACTION_DIM,
        "res_pos": RES_POS.tolist(),
        "res_acc": RES_ACC.tolist(),
    }


class DeepSetPolicy:
    """Deterministic deep-set policy: phi per neighbour, masked sum, MLP on [own, pooled]."""

    def __init__(self, arrays: dict[str, NDArray[np.float64]], meta: dict[str, Any]) -> None:
        self.meta = meta
        self.phi = [(arrays["phi_w0"], arrays["phi_b0"]), (arrays["phi_w1"], arrays["phi_b1"])]
        self.layers = []
        k = 0
        while f"w{k}" in arrays:
            self.layers.append((arrays[f"w{k}"], arrays[f"b{k}"]))
            k += 1
        self.out = (arrays["w_out"], arrays["b_out"])

    @classmethod
    def load(cls, path: str | Path) -> DeepSetPolicy:
        """Read and check a policy file; PolicyFileError names the file and the problem."""
        path = Path(path)
        if not path.is_file():
            raise PolicyFileError(
                f"policy file {str(path)!r}: not found (train one with "
                "`python -m train.deepset` or pass policy_path=...)"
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
        for key, value in layout_meta().items():
            if meta.get(key) != value:
                raise PolicyFileError(
                    f"policy file {str(path)!r}: trained with {key} = {meta.get(key)!r}, this "
                    f"version uses {value!r}: retrain it"
                )
        missing = [k for k in _REQUIRED if k not in arrays]
        if missing:
            raise PolicyFileError(f"policy file {str(path)!r}: missing arrays {missing}")
        pooled = arrays["phi_w1"].shape[0]
        if arrays["phi_w0"].shape[1] != NEIGHBOR_DIM or arrays["w0"].shape[1] != OWN_DIM + pooled:
            raise PolicyFileError(
                f"policy file {str(path)!r}: input sizes {arrays['phi_w0'].shape[1]} / "
                f"{arrays['w0'].shape[1]}, expected {NEIGHBOR_DIM} / {OWN_DIM + pooled}"
            )
        return cls(arrays, meta)

    def pooled(self, rows: NDArray[np.floating], mask: NDArray[np.floating]) -> FloatArray:
        """Sum over neighbours of phi(row) (M, P); padded rows (mask 0) add nothing."""
        x = rows
        for w, b in self.phi:
            x = np.tanh(x @ w.T + b)
        return np.einsum("mkp,mk->mp", x, mask)

    def __call__(self, flat: NDArray[np.floating], k: int) -> FloatArray:
        """Deterministic residual actions (M, 6) in [-1, 1] for flat features (M, flat_dim(k))."""
        own, rows, mask = split_flat(np.asarray(flat, dtype=np.float64), k)
        x = np.concatenate([own, self.pooled(rows, mask)], axis=1)
        for w, b in self.layers:
            x = np.tanh(x @ w.T + b)
        w, b = self.out
        return np.clip(x @ w.T + b, -1.0, 1.0)


def save_policy(
    path: str | Path, arrays: dict[str, NDArray[np.floating]], meta: dict[str, Any]
) -> Path:
    """Write a policy file atomically (temp file + rename): never a half-written checkpoint."""
    path = Path(path)
    meta = {"format": FORMAT, **layout_meta(), **meta}
    with atomic_path(path, ".npz") as tmp:  # numpy would append .npz to any other suffix
        np.savez_compressed(
            tmp,
            meta_json=np.array(json.dumps(meta)),
            **{k: np.asarray(v, dtype=np.float32) for k, v in arrays.items()},
        )
    return path


class DeepSetFollower(VectorController):
    """Reference + learned residual as the setpoint; the onboard Mellinger tracks it."""

    name = "deepset"
    onboard = "mellinger"
    supported_action_types = ("setpoint",)
    default_action_type = "setpoint"

    def __init__(self, env: Any, policy_path: str | Path | None = None, **kw: Any) -> None:
        super().__init__(env, **kw)
        self.policy = DeepSetPolicy.load(policy_path or CHECKPOINT)
        env.onboard_controller = self.onboard  # stabilizer.controller, set from the host
        self.k = (self.layout["neighbors"].stop - self.layout["neighbors"].start) // 6
        self.state = FeatureState(self.n, self.dt)

    def reset(self, seed: int | None = None) -> None:
        """New episode: reseed and forget the error integral and last residual."""
        super().reset(seed)
        self.state.reset()

    def compute(self, obs: FloatArray, idx: NDArray[np.intp]) -> FloatArray:
        """One batched pass: features -> deep-set policy -> setpoints (M, 10)."""
        residual = self.policy(self.state.features(obs, self.layout, idx), self.k)
        self.state.remember(residual, idx)
        return residual_setpoints(obs, self.layout, residual)
