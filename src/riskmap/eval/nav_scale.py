"""The learned costmap's scale in closed loop (``NavigationConfig.costmap_scale``).

The planner scores a plan by its costmap's cost per step plus the goal term (goal weight x
distance to the goal, ``MPPIConfig.goal_weight`` per metre). Only their ratio decides a route,
so a costmap whose whole spread is small against the goal term's cost per step drives like the
zero costmap. ``scaled_costmap_factor`` says which drives the scale applies to (trained methods);
``spread_scale`` derives a scale from a training split's costmaps instead of a hand-tuned number:
the one that makes the costmap's spread over the split one step of goal progress.
"""

from __future__ import annotations

import math

import numpy as np

from riskmap.costmaps import registry

SPREAD_QUANTILES: tuple[float, float] = (0.05, 0.95)
"""The costmap quantiles whose difference ``spread_scale`` calls the spread: the cheap and the
dear ground, past the few cells of either tail."""


def is_scaled(method: str) -> bool:
    """Whether ``NavigationConfig.costmap_scale`` scales ``method``'s costmap: a trained method
    (the registry's ``needs_run``: ``learned``). Not zero, occupancy or the oracle (fixed units
    with their own knobs), nor a method the registry does not hold."""
    entry = registry.find(method)
    return entry is not None and entry.needs_run


def scaled_costmap_factor(method: str, costmap_scale: float) -> float:
    """The factor a drive's costmap of ``method`` is multiplied by: ``costmap_scale`` where
    ``is_scaled(method)``, else 1."""
    return float(costmap_scale) if is_scaled(method) else 1.0


def goal_cost_per_step(goal_weight: float, speed_mps: float, dt_s: float) -> float:
    """The goal term's cost of one plan step [cost/step]: goal_weight [1/m] x speed [m/s] x dt
    [s], the progress one step buys (3.75 for the mpc preset's 10 at its mid speed 2.5 m/s and
    0.15 s)."""
    for name, value in (("goal_weight", goal_weight), ("speed_mps", speed_mps), ("dt_s", dt_s)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value}")
    return float(goal_weight * speed_mps * dt_s)


def spread_scale(
    costmaps: np.ndarray,
    step_cost: float,
    known: np.ndarray | None = None,
    quantiles: tuple[float, float] = SPREAD_QUANTILES,
) -> float:
    """The scale that makes the costmaps' spread one step of goal progress.

    costmaps: [N, nx, ny] cost per step, e.g. a learned run's at nu 0 on its training windows.
    step_cost: the goal term's cost of one step (``goal_cost_per_step``). known: bool [N, nx,
    ny], the cells counted (default all). Returns step_cost / (q_hi - q_lo) of the counted
    values, q the ``quantiles`` (linear interpolation). ValueError for a non-finite value, no
    counted cell, quantiles not 0 <= lo < hi <= 1, or a spread of 0 (a constant costmap has
    no scale that gives it contrast).
    """
    values = np.asarray(costmaps, dtype=np.float64)
    if known is not None:
        mask = np.asarray(known, dtype=bool)
        if mask.shape != values.shape:
            raise ValueError(f"known has shape {mask.shape}; costmaps have {values.shape}")
        values = values[mask]
    values = values.ravel()
    if values.size == 0:
        raise ValueError("costmaps hold no counted cell")
    if not np.all(np.isfinite(values)):
        raise ValueError("costmaps hold non-finite values")
    lo, hi = quantiles
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"quantiles must be 0 <= lo < hi <= 1, got {quantiles}")
    if not (math.isfinite(step_cost) and step_cost > 0):
        raise ValueError(f"step_cost must be a finite number > 0, got {step_cost}")
    q_lo, q_hi = np.quantile(values, [lo, hi])
    spread = float(q_hi - q_lo)
    if spread <= 0:
        raise ValueError(
            f"the costmaps' spread between quantiles {lo} and {hi} is {spread}: a constant "
            "costmap has no scale that gives it contrast"
        )
    return float(step_cost) / spread


__all__ = [
    "SPREAD_QUANTILES",
    "goal_cost_per_step",
    "is_scaled",
    "scaled_costmap_factor",
    "spread_scale",
]
