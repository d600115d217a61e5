"""Seeded wind: a mean wind plus Ornstein-Uhlenbeck gusts, turned into a drag force per drone.

Air velocity at drone i: ``w_i(t) = mean + g(t) + h_i(t)``, with ``g`` a gust shared by the
whole arena and ``h_i`` an optional per-drone part, both first-order Gauss-Markov processes
(stationary sigma ``gust_std`` resp. ``local_std`` per axis, correlation time ``gust_tau``)
advanced with their exact discretisation. The force is quadratic body drag on the AIRSPEED,
``F_i = 1/2 rho CdA |w_i - v_i| (w_i - v_i)`` (world frame, through the centre of mass): it
pushes a hovering drone downwind and brakes a drone moving in still air. (Rotor-induced drag,
linear in rotor speed, is the separate ``drag`` option of the physics world.)

``CdA`` (drag coefficient times frontal area) is an ASSUMPTION for a Crazyflie: ~2e-3 m^2
(body + motors + guards seen edge-on, Cd ~ 1), which gives ~0.011 N = 4 % of a cf2x's weight
in a 3 m/s wind, i.e. a ~2.4 deg lean to hold position.

The ``wind`` option's formats live only here: :func:`wind_option` writes the mapping form
(``{"mean": [vx, vy, vz], "gust_std": s}``, what suites, training and the CLI pass),
:func:`parse_wind_text` reads the command line's ``"vx,vy,vz[;gust_std]"`` into it, and
:func:`parse_wind` turns any accepted form into a :class:`WindConfig`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cdeform_env.common.errors import OptionError

__all__ = ["WindConfig", "WindModel", "parse_wind", "parse_wind_text", "wind_option"]

AIR_DENSITY = 1.225  # kg/m^3, ISA sea level
DEFAULT_CD_AREA = 2.0e-3  # m^2, ASSUMPTION (see module docstring)
#: Gust sigma as a fraction of the mean wind speed when only a mean is given (turbulence
#: intensity of a light breeze, order 10-30 %).
DEFAULT_TURBULENCE = 0.2
DEFAULT_GUST_TAU = 2.0  # s
_KEYS = ("mean", "gust_std", "gust_tau", "local_std", "cd_area")
#: Bounds that keep every force finite (a hurricane is ~70 m/s): speeds and sigmas in m/s,
#: CdA in m^2, tau in s.
MAX_WIND_SPEED = 100.0
MAX_CD_AREA = 1.0
MAX_GUST_TAU = 1.0e5


@dataclass(frozen=True)
class WindConfig:
    """Wind parameters: mean (3,) m/s world frame, gust sigmas (m/s), gust tau (s), CdA (m^2)."""

    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std: float = 0.0
    gust_tau: float = DEFAULT_GUST_TAU
    local_std: float = 0.0
    cd_area: float = DEFAULT_CD_AREA

    def __post_init__(self) -> None:
        mean = tuple(float(x) for x in np.asarray(self.mean, dtype=float).reshape(-1))
        if len(mean) != 3 or not all(math.isfinite(x) and abs(x) <= MAX_WIND_SPEED for x in mean):
            raise OptionError(
                "wind.mean", self.mean, f"3 finite numbers (m/s), each within +-{MAX_WIND_SPEED:g}"
            )
        object.__setattr__(self, "mean", mean)
        for name, high in (
            ("gust_std", MAX_WIND_SPEED),
            ("local_std", MAX_WIND_SPEED),
            ("cd_area", MAX_CD_AREA),
        ):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and 0 <= v <= high):
                raise OptionError(f"wind.{name}", v, f"a finite number in [0, {high:g}]")
        tau = self.gust_tau
        ok = isinstance(tau, (int, float)) and not isinstance(tau, bool)
        if not (ok and math.isfinite(tau) and 0 < tau <= MAX_GUST_TAU):
            raise OptionError("wind.gust_tau", tau, f"a positive time (s) <= {MAX_GUST_TAU:g}")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for metadata / JSON)."""
        return asdict(self)


def wind_option(mean: Sequence[float], gust_std: float) -> dict[str, Any]:
    """The mapping form of the ``wind`` option: mean (m/s, world xyz) and gust sigma (m/s)."""
    return {"mean": [float(x) for x in mean], "gust_std": float(gust_std)}


def parse_wind_text(text: str, field: str = "wind") -> dict[str, Any]:
    """``"vx,vy,vz"`` or ``"vx,vy,vz;gust_std"`` (m/s) -> :func:`wind_option` (gusts 0 if none).

    ``field`` names the value in the error (e.g. ``"--wind"`` for the command line).
    """
    mean_text, _, gust = str(text).partition(";")
    try:
        mean = [float(x) for x in mean_text.split(",")]
        gust_std = float(gust) if gust else 0.0
    except ValueError:
        raise OptionError(field, text, "'vx,vy,vz' or 'vx,vy,vz;gust' (m/s)") from None
    if len(mean) != 3:
        raise OptionError(field, text, "3 components 'vx,vy,vz' (m/s)")
    return wind_option(mean, gust_std)


def parse_wind(value: Any) -> WindConfig | None:
    """Normalise the ``wind`` option.

    ``None`` or 0: no wind. A number ``s``: mean ``(s, 0, 0)`` (blowing towards +x). A 3-vector:
    the mean. With only a mean, gusts get sigma ``DEFAULT_TURBULENCE * |mean|``. A mapping with
    keys ``mean, gust_std, gust_tau, local_std, cd_area`` or a :class:`WindConfig`: as given.
    """
    if value is None or isinstance(value, WindConfig):
        return value
    if isinstance(value, bool):
        raise OptionError("wind", value, "None, a speed (m/s), a 3-vector or a mapping")
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(_KEYS))
        if unknown:
            raise OptionError("wind", dict(value), f"keys among {list(_KEYS)} (unknown: {unknown})")
        data = dict(value)
        if "mean" in data and not isinstance(data["mean"], Sequence | np.ndarray):
            data["mean"] = (float(data["mean"]), 0.0, 0.0)
        if "gust_std" not in data:
            data["gust_std"] = DEFAULT_TURBULENCE * float(np.linalg.norm(data.get("mean", 0.0)))
        return WindConfig(**data)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise OptionError("wind", value, "None, a speed (m/s), a 3-vector or a mapping") from None
    if arr.shape == ():
        if not math.isfinite(float(arr)):
            raise OptionError("wind", value, "a finite speed (m/s)")
        if float(arr) == 0.0:
            return None
        arr = np.array([float(arr), 0.0, 0.0])
    if arr.shape != (3,):
        raise OptionError("wind", value, "a speed (m/s) or a 3-vector (m/s)")
    speed = float(np.linalg.norm(arr)) if np.all(np.isfinite(arr)) else float("nan")
    return WindConfig(mean=tuple(arr.tolist()), gust_std=DEFAULT_TURBULENCE * speed)


class WindModel:
    """Vectorised wind state for N drones; ``force()`` is called once per control step."""

    def __init__(self, config: WindConfig, n_drones: int, dt: float) -> None:
        self.config = config
        self.n = int(n_drones)
        self.dt = float(dt)
        self._a = math.exp(-self.dt / config.gust_tau)
        self._mean = np.asarray(config.mean, dtype=float)
        self._k = 0.5 * AIR_DENSITY * config.cd_area
        self._rng: np.random.Generator | None = None
        self.gust = np.zeros(3)
        self.local = np.zeros((self.n, 3))
        self._first = True

    def reset(self, rng: np.random.Generator) -> None:
        """Draw stationary initial gusts from ``rng`` (kept for the whole episode)."""
        self._rng = rng
        cfg = self.config
        self.gust = cfg.gust_std * rng.normal(size=3)
        self.local = cfg.local_std * rng.normal(size=(self.n, 3))
        self._first = True

    def reset_rows(self, rows: np.ndarray, rng: np.random.Generator) -> None:
        """Fresh per-drone gusts for the drones ``rows`` (N,) bool (the shared gust goes on)."""
        self.local = self.local.copy()
        k = int(np.count_nonzero(rows))
        self.local[rows] = self.config.local_std * rng.normal(size=(k, 3))

    def air_velocity(self) -> np.ndarray:
        """Current air velocity at every drone (N, 3), m/s."""
        return self._mean + self.gust + self.local

    def advance(self) -> None:
        """Advance the gust processes by one control step."""
        if self._rng is None:
            raise RuntimeError("WindModel.reset(rng) must be called first")
        a, s = self._a, math.sqrt(1.0 - self._a**2)
        cfg = self.config
        if cfg.gust_std:
            self.gust = a * self.gust + cfg.gust_std * s * self._rng.normal(size=3)
        if cfg.local_std:
            self.local = a * self.local + cfg.local_std * s * self._rng.normal(size=(self.n, 3))

    def force(self, velocity: np.ndarray) -> np.ndarray:
        """Drag force (N, 3) on drones moving at ``velocity`` (N, 3); then advances the gusts.

        The first call after :meth:`reset` uses the initial gust state.
        """
        if not self._first:
            self.advance()
        self._first = False
        rel = self.air_velocity() - np.asarray(velocity, dtype=float)
        speed = np.sqrt((rel * rel).sum(axis=1, keepdims=True))
        return self._k * speed * rel
