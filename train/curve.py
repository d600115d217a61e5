"""The training curve of a PPO run (train/ppo.py): reward per step and evaluation error."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_training_curve"]


def plot_training_curve(
    history: list[dict[str, Any]],
    path: Path,
    scenarios: Iterable[str],
    best_timesteps: int | None = None,
    title: str = "PPO follower training",
) -> Path:
    """Training curve: train reward per step and evaluation rms error (per scenario) vs steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    steps = [h["timesteps"] for h in history]
    per_step = [h.get("ep_rew_per_step") for h in history]
    if any(v is not None for v in per_step):
        ax1.plot(steps, [np.nan if v is None else v for v in per_step], "o-")
        ax1.set_ylabel("mean reward per step (train)")
    else:  # older histories: episode return, which also varies with the random episode length
        ax1.plot(steps, [h.get("ep_rew_mean") or np.nan for h in history], "o-")
        ax1.set_ylabel("mean episode return (train; random lengths)")
    ax1.set_xlabel("timesteps (agent-steps)")
    ax1.grid(alpha=0.3)
    for name in scenarios:
        ax2.plot(
            steps,
            [100 * h["eval"]["scenarios"][name]["rms_tracking_error"] for h in history],
            "o-",
            label=name,
        )
    if best_timesteps is not None:
        ax2.axvline(best_timesteps, color="k", ls=":", lw=1, label="kept (best scorecard)")
    ax2.set_xlabel("timesteps (agent-steps)")
    ax2.set_ylabel("eval rms tracking error (cm)")
    ax2.set_yscale("log")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
