"""The uav_trajectories poly7 CSV: the file format Crazyswarm uploads, and its reader.

One header row, then one row per polynomial piece with 33 fields ``Duration, x^0..x^7,
y^0..y^7, z^0..z^7, yaw^0..yaw^7`` (ascending powers of the time local to the piece; s, m, rad;
reference.md §3), as ``cdeform export`` writes. Crazyswarm's own files (``figure8.csv``) write
the header in lower case and end every line with a comma (34 fields); a header written as a
comment (``# Duration,...``) is accepted as well. Crazyswarm's loader (``uav_trajectory.py``:
``np.loadtxt(..., skiprows=1, usecols=range(33))``) skips the first line unread, so a file whose
first line is a row of numbers is refused here (that piece would be lost on the real drone).

Every problem is a ScenarioError naming the drone, the file, the row (the file's line, the
header being row 1) and what was expected: missing file, empty file, no or a foreign header,
wrong field count, a non-number, NaN or inf, a non-positive duration, a piece that does not
start where the previous one ended (more than JUMP_TOL), and files of different durations.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdeform_env.common.errors import ScenarioError
from cdeform_env.planner.limits import MAX_ABS, MAX_FILE_BYTES, MAX_TIME

__all__ = [
    "AXES",
    "CSV_COLUMNS",
    "CSV_HEADER",
    "DEGREE",
    "DURATION_TOL",
    "FIRMWARE_MAX_PIECES",
    "JUMP_TOL",
    "PolyPieces",
    "load_trajectories",
    "parse_poly7_csv",
    "polyval",
    "read_poly7_csv",
]

FloatArray = NDArray[np.float64]

DEGREE = 7
AXES = ("x", "y", "z", "yaw")
CSV_COLUMNS = 1 + len(AXES) * (DEGREE + 1)  # 33
COLUMN_NAMES = ["Duration"] + [f"{a}^{k}" for a in AXES for k in range(DEGREE + 1)]
CSV_HEADER = ",".join(COLUMN_NAMES)
#: Every drone's file must last as long as the others' to this (s): far below a control step.
DURATION_TOL = 1e-3
#: A piece must start where the previous one ended to this (m); more is a setpoint jump.
JUMP_TOL = 0.01
#: Crazyflie firmware: trajectory memory holds 31 uncompressed pieces (reference.md §3).
FIRMWARE_MAX_PIECES = 31
_LAYOUT = (
    f"{CSV_COLUMNS} comma-separated numbers per row: Duration, x^0..x^7, y^0..y^7, z^0..z^7, "
    "yaw^0..yaw^7 (one trailing comma allowed)"
)


# ----- one drone's pieces -------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PolyPieces:
    """One drone's piecewise degree-7 polynomial: durations (n,), coeffs (n, 4, 8) x, y, z, yaw."""

    durations: FloatArray
    coeffs: FloatArray
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("durations", "coeffs"):
            value = np.array(getattr(self, name), dtype=float)
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if self.coeffs.shape != (len(self.durations), len(AXES), DEGREE + 1):
            raise ValueError(
                f"coeffs: got shape {self.coeffs.shape}, expected ({len(self.durations)}, 4, 8)"
            )

    @property
    def n_pieces(self) -> int:
        """Number of pieces (CSV rows)."""
        return int(len(self.durations))

    @property
    def total_duration(self) -> float:
        """Sum of the piece durations (s)."""
        return float(np.sum(self.durations))

    @property
    def knots(self) -> FloatArray:
        """Start times of the pieces and the end time, (n + 1,), from 0."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    def evaluate(self, t: ArrayLike, order: int = 0) -> FloatArray:
        """x, y, z (K, 3) or their order-th derivative at t (s from the start, clamped)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        knots = self.knots
        tc = np.clip(t, 0.0, knots[-1])
        k = np.clip(np.searchsorted(knots, tc, side="right") - 1, 0, self.n_pieces - 1)
        out = polyval(self.coeffs[k, :3, :], tc - knots[k], order)
        if order:
            out[(t < 0.0) | (t > knots[-1])] = 0.0
        return out

    def start(self) -> FloatArray:
        """p(0), (3,)."""
        return self.coeffs[0, :3, 0].copy()

    def end(self) -> FloatArray:
        """p(T) at the end of the last piece, (3,)."""
        return self.evaluate(self.total_duration)[0]

    def shifted(self, offset: ArrayLike) -> PolyPieces:
        """The same pieces moved by offset (3,) in x, y, z (relative start, export)."""
        coeffs = np.array(self.coeffs)
        coeffs[:, :3, 0] += np.asarray(offset, dtype=float)
        return PolyPieces(self.durations, coeffs, self.source)


def polyval(coeffs: FloatArray, s: FloatArray, order: int = 0) -> FloatArray:
    """Ascending-power polynomials coeffs (..., D, 8) or their order-th derivative at s (...)."""
    powers = np.arange(DEGREE + 1)
    factor = np.ones(DEGREE + 1)
    for j in range(order):
        factor = factor * np.maximum(powers - j, 0)
    basis = factor * np.asarray(s, dtype=float)[..., None] ** np.maximum(powers - order, 0)
    return np.einsum("...dk,...k->...d", coeffs, basis)


# ----- the CSV reader -----------------------------------------------------------------------
def _normalise_header(line: str) -> list[str]:
    text = line.strip()
    if text.startswith("#"):
        text = text[1:]
    names = [x.strip().lower() for x in text.split(",")]
    if names and names[-1] == "":
        names = names[:-1]
    return names


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_poly7_csv(text: str, *, agent: str, source: str) -> PolyPieces:
    """Parse poly7 CSV text; every error is a ScenarioError naming drone, file, row, expectation.

    Rows are the file's lines counted from 1 (the header is row 1); blank lines are skipped.
    """
    where = f"trajectories.{agent} ({source}"
    rows = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not rows:
        raise ScenarioError(
            f"{where})", "an empty file", f"a header row ({CSV_HEADER}) and one row per piece"
        )
    n0, header = rows[0]
    names = _normalise_header(header)
    if all(_is_number(x) for x in names if x):
        raise ScenarioError(
            f"{where}, row {n0})",
            header.strip()[:40],
            f"a header row first ({CSV_HEADER}): Crazyswarm's loader skips the first line "
            "unread, so this piece would be lost on the real drone",
        )
    if names != [c.lower() for c in COLUMN_NAMES]:
        raise ScenarioError(
            f"{where}, row {n0})",
            header.strip()[:60],
            f"the header {CSV_HEADER} (ascending powers; case, spaces, a leading '#' and a "
            "trailing comma are ignored)",
        )
    if len(rows) < 2:
        raise ScenarioError(f"{where})", "a header only", "at least one polynomial row after it")
    values = np.empty((len(rows) - 1, CSV_COLUMNS))
    for r, (n, line) in enumerate(rows[1:]):
        fields = [x.strip() for x in line.split(",")]
        if len(fields) == CSV_COLUMNS + 1 and fields[-1] == "":
            fields = fields[:-1]
        if len(fields) != CSV_COLUMNS:
            raise ScenarioError(f"{where}, row {n})", f"{len(fields)} fields", _LAYOUT)
        for c, token in enumerate(fields):
            try:
                x = float(token)
            except ValueError:
                raise ScenarioError(
                    f"{where}, row {n})",
                    token,
                    f"a number in column {c + 1} ({COLUMN_NAMES[c]})",
                ) from None
            if not math.isfinite(x):
                raise ScenarioError(
                    f"{where}, row {n})",
                    token,
                    f"a finite number in column {c + 1} ({COLUMN_NAMES[c]})",
                )
            values[r, c] = x
        if not values[r, 0] > 0:
            raise ScenarioError(
                f"{where}, row {n})",
                fields[0],
                "a positive piece duration (s) in column 1 (Duration)",
            )
    pieces = PolyPieces(values[:, 0], values[:, 1:].reshape(-1, len(AXES), DEGREE + 1), source)
    _check_bounded(pieces, [n for n, _ in rows[1:]], where)
    ends = polyval(pieces.coeffs[:-1, :3], pieces.durations[:-1])  # (n - 1, 3)
    jumps = np.linalg.norm(pieces.coeffs[1:, :3, 0] - ends, axis=1)
    bad = np.flatnonzero(jumps > JUMP_TOL)
    if len(bad):
        k = int(bad[0])
        raise ScenarioError(
            f"{where}, row {rows[k + 2][0]})",
            f"a start at {np.round(pieces.coeffs[k + 1, :3, 0], 4).tolist()} m",
            f"the end of the previous piece, {np.round(ends[k], 4).tolist()} m (within "
            f"{JUMP_TOL * 100:g} cm): a jump would step the drone's setpoint",
        )
    return pieces


#: Largest |derivative| (m/s, m/s^2) a piece may reach: far beyond any drone, float32-safe.
MAX_RATE = 1.0e9


def _check_bounded(pieces: PolyPieces, row_numbers: list[int], where: str) -> None:
    """Durations within MAX_TIME; each piece's x, y, z within MAX_ABS and its velocity and
    acceleration within MAX_RATE (sampled at 9 points per piece), so a plan of these pieces
    stays finite everywhere (no overflow warnings, no inf in observations)."""
    total = pieces.total_duration
    if total > MAX_TIME:
        raise ScenarioError(f"{where})", f"{total:.6g} s", f"pieces lasting at most {MAX_TIME:g} s")
    frac = np.linspace(0.0, 1.0, 9)
    s = pieces.durations[:, None] * frac  # (n, 9)
    with np.errstate(over="ignore", invalid="ignore"):
        for order, bound, what in ((0, MAX_ABS, "m"), (1, MAX_RATE, "m/s"), (2, MAX_RATE, "m/s^2")):
            vals = polyval(pieces.coeffs[:, None, :3, :], s, order)  # (n, 9, 3)
            bad = ~(np.abs(vals) <= bound).all(axis=(1, 2))
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                name = ("positions", "velocities", "accelerations")[order]
                raise ScenarioError(
                    f"{where}, row {row_numbers[k]})",
                    f"{name} up to {float(np.nanmax(np.abs(vals[k]))):.3g} {what}",
                    f"{name} within {bound:g} {what} (finite; check the coefficients)",
                )


def read_poly7_csv(path: str | Path, *, agent: str) -> PolyPieces:
    """Read one drone's poly7 CSV (see :func:`parse_poly7_csv`); a missing file names the drone."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(
            f"trajectories.{agent}",
            str(path),
            "an existing CSV file (paths are relative to the scenario's YAML file)",
        )
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ScenarioError(
                f"trajectories.{agent}", str(path), f"a CSV file of at most {MAX_FILE_BYTES} bytes"
            )
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"trajectories.{agent}", str(path), "a text CSV file") from None
    except OSError as exc:
        raise ScenarioError(
            f"trajectories.{agent}", str(path), f"a readable file ({exc.strerror})"
        ) from None
    return parse_poly7_csv(text, agent=agent, source=str(path))


def load_trajectories(
    files: Mapping[str, str], agents: Sequence[str]
) -> tuple[list[PolyPieces], float]:
    """Read one file per agent (in agent order) and check that their durations agree.

    Returns the pieces and T, the longest duration. The duration most files share (the first
    drone's on a tie) is the reference; the first file that differs from it by more than
    DURATION_TOL is named with both durations.
    """
    pieces = [read_poly7_csv(files[a], agent=a) for a in agents]
    totals = np.array([p.total_duration for p in pieces])
    agree = (np.abs(totals[:, None] - totals[None, :]) <= DURATION_TOL).sum(axis=1)
    ref = int(np.argmax(agree))  # first of the largest group
    for a, p, total in zip(agents, pieces, totals, strict=True):
        if abs(total - totals[ref]) > DURATION_TOL:
            raise ScenarioError(
                f"trajectories.{a} ({p.source})",
                f"{total:.6g} s",
                f"the duration of the other files: {agents[ref]}'s lasts {totals[ref]:.6g} s "
                f"(all drones' files must agree within {DURATION_TOL * 1e3:g} ms)",
            )
    return pieces, float(totals.max())
