"""Read a `cdeform export` folder back: the trajectory scenario it would upload.

``load_export_folder`` turns a folder written by crazyswarm.py into a trajectory scenario, so
that `cdeform fly DIR` flies exactly what would be uploaded (export -> simulator -> hardware):

- the drones of ``crazyflies.yaml`` (Crazyswarm's ``crazyflies:`` ids, or Crazyswarm2's
  enabled ``robots:``), named cf1..cfN;
- their ``cfN.csv`` files, flown absolute: the export's README starts them with
  ``startTrajectory(..., relative=False)``, and each drone starts hovering at its file's start,
  where the README's step 4 (``goTo``) sends it;
- from ``export.json``: delta, r, hold and t0 (the scenario's defaults for a folder without it).

``crazyflies.yaml``'s initialPosition is where a drone sits on the floor before take-off (z =
the export's initial_z). It is checked against the file's start and a mismatch is reported as
a warning, not flown: take-off and the go-to are not simulated.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cdeform_env.common.errors import ExportError, ScenarioError
from cdeform_env.outputs.export.crazyswarm import GENERATOR, MANIFEST
from cdeform_env.planner.bounded_yaml import load_yaml_file
from cdeform_env.planner.scenario import Scenario, load_scenario

__all__ = ["FLOOR_TOL", "ExportFolder", "load_export_folder"]

#: crazyflies.yaml's initialPosition and the file's start may differ this much (m).
FLOOR_TOL = 0.01


@dataclass(frozen=True)
class ExportFolder:
    """An export folder read back: the trajectory scenario it flies, and what else it says."""

    path: Path
    flavor: str
    scenario: Scenario
    manifest: dict[str, Any]
    floor_positions: dict[str, list[float]]
    max_errors: dict[str, float]
    warnings: list[str]


def _robots(conf: Any, source: Path) -> tuple[str, dict[str, list[float]]]:
    """(flavor, {cfN: initial position}) of a crazyflies.yaml (enabled robots only)."""
    found: dict[str, Any] = {}
    if isinstance(conf, dict) and isinstance(conf.get("crazyflies"), list):
        flavor = "crazyswarm"
        for k, entry in enumerate(conf["crazyflies"]):
            if not isinstance(entry, dict) or not isinstance(entry.get("id"), int):
                raise ExportError(f"{source}: crazyflies[{k}] has no integer id")
            found[f"cf{entry['id']}"] = entry.get("initialPosition")
    elif isinstance(conf, dict) and isinstance(conf.get("robots"), dict):
        flavor = "crazyswarm2"
        for name, entry in conf["robots"].items():
            if isinstance(entry, dict) and entry.get("enabled", True) is False:
                continue
            found[str(name)] = entry.get("initial_position") if isinstance(entry, dict) else None
    else:
        raise ExportError(
            f"{source}: expected Crazyswarm's `crazyflies:` list or Crazyswarm2's `robots:` mapping"
        )
    n = len(found)
    if not n or sorted(found) != sorted(f"cf{i}" for i in range(1, n + 1)):
        raise ExportError(
            f"{source}: robots {', '.join(sorted(found)) or 'none'}, expected cf1..cf{max(n, 1)} "
            "(the simulator names its drones cf1..cfN; `cdeform export` writes them so)"
        )
    out = {}
    for name in (f"cf{i}" for i in range(1, n + 1)):
        pos = found[name]
        try:
            arr = np.asarray(pos, dtype=float)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ExportError(f"{source}: {name}'s initial position {pos!r} is not 3 numbers")
        out[name] = arr.tolist()
    return flavor, out


def load_export_folder(
    folder: str | Path, *, allow_unsafe: bool = False, hold: float | None = None
) -> ExportFolder:
    """Read a `cdeform export` folder as the trajectory scenario it uploads (module docstring).

    hold overrides the manifest's hold (s). Errors: ExportError for the folder and its YAML /
    manifest, ScenarioError (naming drone, file and row) for a CSV.
    """
    path = Path(folder)
    conf_path = path / "crazyflies.yaml"
    if not path.is_dir() or not conf_path.is_file():
        raise ExportError(
            f"{str(path)!r}: expected a `cdeform export` folder (crazyflies.yaml and one cfN.csv "
            "per drone)"
        )
    warnings: list[str] = []
    manifest: dict[str, Any] = {}
    if (path / MANIFEST).is_file():
        try:
            manifest = json.loads((path / MANIFEST).read_text())
        except (OSError, ValueError, RecursionError):
            raise ExportError(f"{path / MANIFEST}: not readable JSON") from None
        if not isinstance(manifest, dict) or manifest.get("generator") != GENERATOR:
            raise ExportError(f"{path / MANIFEST}: not a `{GENERATOR}` manifest")
    else:
        warnings.append(f"no {MANIFEST}: delta, radius, hold and t0 take their defaults")
    try:
        conf = load_yaml_file(conf_path)
    except ScenarioError as exc:
        raise ExportError(f"{conf_path}: not a readable YAML file ({exc.expected})") from None
    flavor, floor = _robots(conf, conf_path)
    if manifest.get("relative"):
        raise ExportError(f"{path / MANIFEST}: relative trajectories are not an export's")
    data: dict[str, Any] = {
        "name": f"{manifest['scenario']}-{flavor}" if manifest.get("scenario") else path.name,
        "trajectories": {name: str(path / f"{name}.csv") for name in floor},
        "relative": False,
    }
    for key, field_name in (
        ("hold_s", "hold"),
        ("t0_s", "t0"),
        ("delta_m", "delta"),
        ("radius_m", "radius"),
    ):
        if manifest.get(key) is not None:
            data[field_name] = manifest[key]
    if hold is not None:
        data["hold"] = hold
    scenario = load_scenario(data, allow_unsafe=allow_unsafe)
    if manifest.get("duration_s") is not None:
        if abs(float(manifest["duration_s"]) - scenario.duration) > 1e-6:
            warnings.append(
                f"the CSVs last {scenario.duration:.6g} s but {MANIFEST} says "
                f"{float(manifest['duration_s']):.6g} s (edited after the export?)"
            )
    start = scenario.positions_array
    # z of initialPosition: the export's initial_z (None: the start itself; 0 in manifests that
    # predate the key, the export's default); unknown without a manifest, so x-y only.
    z_floor = manifest.get("initial_z_m", 0.0) if manifest else "xy"
    for i, (name, pos) in enumerate(floor.items()):
        expected, got = np.array(start[i]), np.asarray(pos)
        if z_floor == "xy":
            expected, got = expected[:2], got[:2]
        elif z_floor is not None:
            expected[2] = float(z_floor)
        if np.linalg.norm(got - expected) > FLOOR_TOL:
            warnings.append(
                f"{name}: crazyflies.yaml places it at {np.round(pos, 3).tolist()}, not below "
                f"its trajectory's start {np.round(start[i], 3).tolist()}: the real drone flies "
                "there first (README step 4); the simulator starts at the trajectory's start"
            )
    errors = {k: float(v) for k, v in (manifest.get("max_error_m") or {}).items()}
    return ExportFolder(path, flavor, scenario, manifest, floor, errors, warnings)
