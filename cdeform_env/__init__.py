"""cdeform: Crazyflie quadcopters as the particles of a deforming body (PettingZoo + PyBullet).

The public API:

- the environment, PettingZoo's module convention: ``make_env(scenario, **options)`` and
  ``parallel_env(...)`` (ParallelEnv), ``env(...)`` (AEC), with options ``EnvOptions``;
- the planner: ``load_scenario``, ``Scenario``, ``DeformationPlan``, ``KeyframedPlan`` (a
  sequence of keyframes), ``TrajectoryPlan`` (a scenario of Crazyswarm poly7 CSV trajectories);
- the errors: ``CdeformError`` and its subclasses (``cdeform_env.common.errors``).

``import cdeform_env`` stays light: the env (PyBullet, PettingZoo) is imported on first use of
``make_env`` / ``parallel_env`` / ``env`` / ``EnvOptions`` (module ``__getattr__``).
"""

from __future__ import annotations

from typing import Any

from cdeform_env.common.errors import (
    CdeformError,
    ControllerError,
    OptionError,
    ScenarioError,
    UnsafePlanError,
    UsageError,
    ValidationError,
)
from cdeform_env.planner.keyframes import KeyframedPlan
from cdeform_env.planner.plan import DeformationPlan
from cdeform_env.planner.scenario import Scenario, load_scenario
from cdeform_env.planner.trajectory import TrajectoryPlan

__version__ = "0.1.0"

__all__ = [
    "CdeformError",
    "ControllerError",
    "DeformationPlan",
    "EnvOptions",
    "KeyframedPlan",
    "OptionError",
    "Scenario",
    "ScenarioError",
    "TrajectoryPlan",
    "UnsafePlanError",
    "UsageError",
    "ValidationError",
    "__version__",
    "env",
    "load_scenario",
    "make_env",
    "parallel_env",
]

#: lazily imported names -> their name in cdeform_env.flight.env
_ENV_API = {
    "make_env": "make_env",
    "parallel_env": "parallel_env",
    "env": "aec_env",
    "EnvOptions": "EnvOptions",
}


def __getattr__(name: str) -> Any:
    """make_env, parallel_env, env (the AEC env) and EnvOptions, imported on first use."""
    if name in _ENV_API:
        from cdeform_env.flight import env as flight_env

        value = getattr(flight_env, _ENV_API[name])
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cdeform_env' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
