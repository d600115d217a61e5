"""The obstacle-clearance certificate of a deformation plan (provably conservative).

A drone is a ball of radius r tracking its reference within delta, so it cannot touch an
obstacle while the reference stays at least delta + r from it. The certificate bounds
min over t, drones i, obstacles m of dist(r_i(t), O_m) from below:

1. A rigorous speed bound per segment. On a segment r(beta) = c + R(beta) E(beta) (r0 - c) +
   d(beta) with dr/dt = beta'(tau)/T [(R'E + R E')(r0 - c) + d_f - d_0]. Every 3-2-1 factor
   contributes |d angle / d beta| to the spectral norm of the derivative, so ||R'|| <=
   sum |Delta rotation|, ||E|| <= s_max (the larger end strains; strains are E's eigenvalues),
   ||E'|| <= 2 s_max sum |Delta shear angles| + max |Delta strains|; with |beta'| <= 15/8:
   |dr/dt| <= v_bar = 15 / (8 T) [(sum|Delta rot| s_max + 2 s_max sum|Delta angles| +
   max|Delta strains|) |r0 - c| + |Delta d|]. Holds between segments have zero speed.
2. Branch and bound on f(t) = min over drones and obstacles of the distance, which is
   v_bar-Lipschitz in t (the distance to a solid is 1-Lipschitz in the point). On [a, b],
   f(t) >= max(f(a) - v_bar (t - a), f(b) - v_bar (b - t)), whose minimum is
   lb = (f(a) + f(b) - v_bar (b - a)) / 2. Each segment starts on a grid of COARSE_STEP s
   (knots included); every interval whose lb lies below (best sample - resolution) is split at
   its midpoint, until none does (0.5 mm by default; at most MAX_SAMPLES evaluations, after
   which the achieved resolution is reported). Holds are static: their end samples cover them.
3. Verdict: safe only if lower_bound = min(best sample, min lb) >= delta + r. The reported
   minimum is the best sample refined by a local bounded search (an attained value), so the
   true minimum lies in [lower_bound, min_distance].

Distances are exact signed distances (planner.obstacles): negative means the reference itself
is inside the solid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from cdeform_env.planner.keyframes import segments_of
from cdeform_env.planner.obstacles import Obstacle, obstacle_names, signed_distance
from cdeform_env.planner.plan import DeformationPlan

__all__ = ["DEFAULT_RESOLUTION", "ClearanceReport", "clearance_report", "segment_speed_bound"]

#: Largest amount (m) the true minimum may lie below the best sample (the split criterion).
DEFAULT_RESOLUTION = 5e-4
#: The first grid of every segment (s).
COARSE_STEP = 0.05
#: Most distance evaluations per segment; beyond it the resolution grows (and is reported).
MAX_SAMPLES = 400_000
#: What `cdeform plan` states about the method.
METHOD = (
    "v_bar: a rigorous bound on the reference speed (|beta'| <= 15/8 over T times the norms "
    "of dQ/dbeta and dd/dbeta); f(t) = min distance to the obstacles is v_bar-Lipschitz, so on "
    "each sampled interval [a, b] f >= (f(a) + f(b) - v_bar (b - a)) / 2; intervals whose "
    "bound lies more than resolution below the best sample are split until none does; "
    "lower_bound = min of those bounds; safe only if lower_bound >= delta + r"
)


@dataclass(frozen=True)
class ClearanceReport:
    """Smallest reference-to-obstacle distance over the plan, and its certified lower bound."""

    min_distance: float  # attained (sampled then refined): an upper bound on the true minimum
    lower_bound: float  # certified: the true minimum is at least this
    drone: int | None  # 0-based
    obstacle: int | None  # 0-based
    obstacle_name: str | None
    t: float | None
    point: tuple[float, float, float] | None  # the reference at that time
    required: float  # delta + r
    resolution: float  # min_distance - lower_bound: how wide the true minimum's bracket is
    speed_bound: float
    n_samples: int
    delta: float
    radius: float

    @property
    def safe(self) -> bool:
        """True when the certified lower bound is at least delta + r (no obstacle: True)."""
        return self.drone is None or bool(self.lower_bound >= self.required - 1e-12)

    @property
    def margin(self) -> float:
        """lower_bound - (delta + r) (m): negative when unsafe."""
        return float(self.lower_bound - self.required)


def _min_distance(
    seg: DeformationPlan, obstacles: list[Obstacle], t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """f(t) (K,) = the smallest signed distance of any reference to any obstacle, and the
    (drone, obstacle) (K, 2) where it is attained."""
    dist = signed_distance(obstacles, seg.sample(t).positions)  # (K, N, M)
    flat = dist.reshape(len(t), -1)
    idx = np.argmin(flat, axis=1)
    who = np.stack(np.unravel_index(idx, dist.shape[1:]), axis=1)
    return flat[np.arange(len(t)), idx], who


def segment_speed_bound(seg: DeformationPlan) -> np.ndarray:
    """(N,) rigorous upper bound on each drone's reference speed over one segment (m/s)."""
    d_rot = float(np.abs(seg.rotation - seg.start_rotation).sum())
    d_ang = float(np.abs(seg.final_angles - seg.start_angles).sum())
    d_eps = float(np.abs(seg.final_strains - seg.start_strains).max())
    s_max = float(max(seg.final_strains.max(), seg.start_strains.max()))
    dq = d_rot * s_max + 2.0 * s_max * d_ang + d_eps  # >= ||dQ/dbeta||_2 on the segment
    rel = np.linalg.norm(seg.initial_positions - seg.center, axis=1)
    dd = float(np.linalg.norm(seg.translation - seg.start_translation))
    return 15.0 / (8.0 * seg.duration) * (dq * rel + dd)


def clearance_report(
    plan: DeformationPlan,
    obstacles: list[Obstacle],
    delta: float,
    radius: float,
    *,
    resolution: float = DEFAULT_RESOLUTION,
) -> ClearanceReport:
    """The certificate of module docstring for a DeformationPlan or KeyframedPlan."""
    names = obstacle_names(obstacles)
    required = float(delta + radius)
    if not obstacles:
        return ClearanceReport(
            math.inf, math.inf, None, None, None, None, None, required, 0.0, 0.0, 0, delta, radius
        )
    segs = segments_of(plan)
    best = (math.inf, 0, 0, 0.0, 0)  # distance, drone, obstacle, t, segment
    lower, v_top, total = math.inf, 0.0, 0
    for k, seg in enumerate(segs):
        v_bar = float(segment_speed_bound(seg).max())
        v_top = max(v_top, v_bar)
        n = max(2, int(math.ceil(seg.duration / COARSE_STEP)) + 1)
        t = np.linspace(seg.t0, seg.end_time, n)
        f, who = _min_distance(seg, obstacles, t)
        a, b, fa, fb = t[:-1], t[1:], f[:-1], f[1:]
        evals = n
        m = int(np.argmin(f))
        if f[m] < best[0]:
            best = (float(f[m]), int(who[m, 0]), int(who[m, 1]), float(t[m]), k)
        while True:
            lb = 0.5 * (fa + fb - v_bar * (b - a))
            split = lb < best[0] - resolution
            if not split.any() or evals + int(split.sum()) > MAX_SAMPLES:
                lower = min(lower, float(lb.min()))
                break
            a, b, fa, fb = a[split], b[split], fa[split], fb[split]
            mid = 0.5 * (a + b)
            fm, who = _min_distance(seg, obstacles, mid)
            evals += len(mid)
            j = int(np.argmin(fm))
            if fm[j] < best[0]:
                best = (float(fm[j]), int(who[j, 0]), int(who[j, 1]), float(mid[j]), k)
            a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
            fa, fb = np.concatenate([fa, fm]), np.concatenate([fm, fb])
        total += evals
    sampled, i, m, t_min, k = best
    seg = segs[k]
    refined = sampled
    h = min(COARSE_STEP, seg.duration)
    lo, hi = max(seg.t0, t_min - h), min(seg.end_time, t_min + h)
    if hi > lo:  # the attained minimum near the best sample (reported, not the verdict)

        def gap(x: float) -> float:
            p = seg.sample(np.array([x])).positions[0, i]
            return float(obstacles[m].signed_distance(p))

        res = minimize_scalar(gap, bounds=(lo, hi), method="bounded", options={"xatol": 1e-9})
        if res.fun < sampled:
            refined, t_min = float(res.fun), float(res.x)
    lower = min(lower, sampled, refined)
    point = plan.positions(t_min)[i]
    return ClearanceReport(
        min_distance=refined,
        lower_bound=lower,
        drone=i,
        obstacle=m,
        obstacle_name=names[m],
        t=t_min,
        point=tuple(float(x) for x in point),  # type: ignore[arg-type]
        required=required,
        resolution=refined - lower,
        speed_bound=v_top,
        n_samples=total,
        delta=float(delta),
        radius=float(radius),
    )
