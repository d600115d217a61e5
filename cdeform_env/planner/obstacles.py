"""Static obstacles of a scenario and their exact signed distance (pure numpy + pydantic).

YAML: ``obstacles: [{box: {center, size, angles}}, {cylinder: {center, radius, height}}, ...]``
with an optional ``name`` per entry (default ``obstacle1``, ``obstacle2``, ...). Units m, rad.

- box: a cuboid of full edge lengths ``size`` centred on ``center``; ``angles`` (default 0) are
  the 3-2-1 angles (phi, theta, psi) of its orientation: its body axes are the columns of
  R = Rz(psi) Ry(theta) Rx(phi) (the same rotation as a keyframe's ``rotation``). A slanted
  slot is two boxes rolled by phi.
- cylinder: axis vertical (world z), ``center`` the middle of the axis, ``height`` its length.

:func:`signed_distance` is the exact Euclidean signed distance (positive outside, negative
inside) from points to each obstacle's solid; it is 1-Lipschitz in the point, which is what the
clearance certificate (planner.clearance) relies on. The PyBullet world builds the same solids
(flight/physics/obstacles.py) so a drone touching one is the ``obstacle`` event.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, model_validator

from cdeform_env.common.errors import ScenarioError
from cdeform_env.planner.deformation import rotation_321

__all__ = ["BoxShape", "CylinderShape", "Obstacle", "obstacle_names", "signed_distance"]

FloatArray = NDArray[np.float64]


def _finite(values: tuple[float, ...]) -> bool:
    return all(math.isfinite(x) for x in values)


class BoxShape(BaseModel):
    """A cuboid: centre, full edge lengths, 3-2-1 orientation angles."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    angles: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _check(self) -> BoxShape:
        if not _finite(self.center + self.size + self.angles):
            raise ScenarioError("box", self.model_dump(), "finite center, size and angles")
        if min(self.size) <= 0:
            raise ScenarioError("box.size", list(self.size), "three positive edge lengths (m)")
        return self

    def rotation(self) -> FloatArray:
        """Body-to-world rotation (columns: the box's axes)."""
        return rotation_321(np.asarray(self.angles, dtype=float))


class CylinderShape(BaseModel):
    """A vertical cylinder: centre of its axis, radius, height."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    center: tuple[float, float, float]
    radius: float
    height: float

    @model_validator(mode="after")
    def _check(self) -> CylinderShape:
        if not _finite(self.center + (self.radius, self.height)):
            raise ScenarioError("cylinder", self.model_dump(), "finite center, radius, height")
        if self.radius <= 0 or self.height <= 0:
            raise ScenarioError("cylinder", self.model_dump(), "a positive radius and height (m)")
        return self


class Obstacle(BaseModel):
    """One static obstacle: exactly one of ``box`` or ``cylinder``, and an optional name."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    box: BoxShape | None = None
    cylinder: CylinderShape | None = None
    name: str | None = None

    @model_validator(mode="after")
    def _one(self) -> Obstacle:
        if (self.box is None) == (self.cylinder is None):
            raise ScenarioError(
                "obstacle",
                self.model_dump(exclude_none=True),
                "exactly one of {box: {center, size}} or {cylinder: {center, radius, height}}",
            )
        return self

    @property
    def kind(self) -> str:
        """``"box"`` or ``"cylinder"``."""
        return "box" if self.box is not None else "cylinder"

    @property
    def center(self) -> FloatArray:
        """The solid's centre (m)."""
        shape: Any = self.box if self.box is not None else self.cylinder
        return np.asarray(shape.center, dtype=float)

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        """Exact signed distance (m) from points (..., 3) to the solid (< 0 inside)."""
        pts = np.asarray(points, dtype=float)
        if self.box is not None:
            rot = self.box.rotation()
            local = (pts - self.center) @ rot  # world -> box frame (R^T p)
            q = np.abs(local) - 0.5 * np.asarray(self.box.size)
            outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
            inside = np.minimum(q.max(axis=-1), 0.0)
            return outside + inside
        cyl = self.cylinder
        assert cyl is not None
        rel = pts - self.center
        radial = np.hypot(rel[..., 0], rel[..., 1]) - cyl.radius
        axial = np.abs(rel[..., 2]) - 0.5 * cyl.height
        outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
        inside = np.minimum(np.maximum(radial, axial), 0.0)
        return outside + inside

    def bounding_corners(self) -> FloatArray:
        """(8, 3) corners of the box, or of the cylinder's bounding box (for figures)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        if self.box is not None:
            half = 0.5 * np.asarray(self.box.size)
            return self.center + (signs * half) @ self.box.rotation().T
        cyl = self.cylinder
        assert cyl is not None
        half = np.array([cyl.radius, cyl.radius, 0.5 * cyl.height])
        return self.center + signs * half


def signed_distance(obstacles: list[Obstacle], points: ArrayLike) -> FloatArray:
    """Signed distances (..., M) from points (..., 3) to each of M obstacles."""
    pts = np.asarray(points, dtype=float)
    if not obstacles:
        return np.empty(pts.shape[:-1] + (0,))
    return np.stack([o.signed_distance(pts) for o in obstacles], axis=-1)


def obstacle_names(obstacles: list[Obstacle]) -> list[str]:
    """Each obstacle's name (its own, else ``obstacle<k>``, 1-based)."""
    return [o.name or f"obstacle{k + 1}" for k, o in enumerate(obstacles)]
