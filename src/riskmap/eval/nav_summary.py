"""Table III's rows and paired comparisons: drives grouped per (method, nu) over courses.

``summarize`` gives per (method, nu) the mean of each metric with its 95% bootstrap CI over
courses (``riskmap.eval.statistics.mean_ci``); ``paired_comparisons`` every row against every
baseline present (the registry's ``baseline`` methods: the zero costmap, both occupancy
baselines), per metric of ``PAIRED_METRICS``, the mean per-course difference with its paired
bootstrap CI over the courses both drove. Which methods ignore nu, the baselines and the row
order come from the method registry (``riskmap.costmaps.registry``). Drives are compared only
when comparable (``check_comparable``). ``riskmap.eval.nav_table`` adds the findings and Markdown.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from riskmap.costmaps import registry
from riskmap.eval.nav_scale import is_scaled
from riskmap.eval.safety import CAUSES
from riskmap.eval.statistics import mean_ci, paired_bootstrap

SUMMARY_METRICS: tuple[str, ...] = (
    "interventions",
    "autonomous_distance_m",
    "autonomous_speed_mps",
    "true_cost_per_km",
    "tall_grass_distance_m",
    "hidden_risk_distance_m",
    "min_lethal_distance_m",
    "distance_per_intervention_m",
    "autonomous_time_s",
    "real_time_factor",
)
"""The metrics ``summarize`` averages over courses (with a CI)."""
PAIRED_METRICS: tuple[str, ...] = (
    "interventions",
    "true_cost_per_km",
    "tall_grass_distance_m",
    "hidden_risk_distance_m",
)
"""The metrics compared course by course against each baseline."""
SETTINGS_IGNORED: tuple[str, ...] = ("threads",)
"""Fields of a drive's resolved config (``settings.config``) that may differ between drives of
one table (they do not change what is driven); every other field must agree."""
_NO_VALUE = float("nan")


def baselines() -> dict[str, str]:
    """The baselines every row is compared against and their Table III names: the registry's
    ``baseline`` methods (the floor; the occupancy threshold fit on the training split; the
    authors' fixed 0.5 m)."""
    return {m.name: m.nav_label or m.label for m in registry.methods() if m.baseline}


def nu_free() -> tuple[str, ...]:
    """The registered methods that ignore nu (``Method.uses_nu`` false)."""
    return tuple(m.name for m in registry.methods() if not m.uses_nu)


def group_key(result: dict[str, Any]) -> tuple[str, float | None]:
    """(method, nu) of a drive; nu None for the methods that ignore it (``Method.uses_nu``)."""
    method = str(result["method"])
    return method, float(result["nu"]) if registry.uses_nu(method) else None


def course_key(result: dict[str, Any]) -> int:
    """The course a drive drove (its world seed: one course per world)."""
    return int(result["course"]["world_seed"])


def check_comparable(results: Sequence[dict[str, Any]]) -> None:
    """ValueError unless the drives can share one table (see the module docstring)."""
    learned_costmap_scale(results)
    seen: dict[tuple[str, float | None, int], int] = {}
    waypoints: dict[int, tuple[Any, int]] = {}
    settings: tuple[str, int] | None = None
    for k, r in enumerate(results):
        key = (*group_key(r), course_key(r))
        if key in seen:
            raise ValueError(
                f"results {seen[key]} and {k} are both {key[0]} (nu {key[1]}) on course {key[2]}: "
                "one drive per method and course (keep them in separate folders)"
            )
        seen[key] = k
        route = json.dumps(r["course"].get("waypoints"))
        if waypoints.setdefault(key[2], (route, k))[0] != route:
            raise ValueError(
                f"results {waypoints[key[2]][1]} and {k} drove different waypoints in world "
                f"{key[2]} (different course settings): drives must be on the same courses"
            )
        config = r.get("settings", {}).get("config")
        if config is None:
            continue
        compared = comparable_settings(config)
        mine = json.dumps(compared, sort_keys=True)
        if settings is None:
            settings = (mine, k)
        elif settings[0] != mine:
            first = json.loads(settings[0])
            differ = sorted(
                p for p in set(first) | set(compared) if first.get(p) != compared.get(p)
            )
            raise ValueError(
                f"results {settings[1]} and {k} ran with different {', '.join(differ)} settings: "
                "a table compares drives of one setup only (keep them in separate folders)"
            )


def comparable_settings(config: dict[str, Any]) -> dict[str, Any]:
    """A drive's resolved config as ``check_comparable`` compares every drive's: without
    ``SETTINGS_IGNORED`` and without ``costmap_scale``, which only a trained method's costmap
    feels (``riskmap.eval.nav_scale``) and which is compared among those drives only."""
    return {p: v for p, v in config.items() if p not in (*SETTINGS_IGNORED, "costmap_scale")}


def learned_costmap_scale(results: Sequence[dict[str, Any]]) -> float | None:
    """The ``costmap_scale`` every drive whose costmap it scales ran at (``is_scaled``; a drive
    of older code, without the field, ran at 1); None when no drive is of such a method.
    ValueError when two differ: the zero costmap, occupancy and the oracle share a table with a
    learned row at any scale, two learned rows at different scales do not."""
    first: tuple[float, int] | None = None
    for k, r in enumerate(results):
        if not is_scaled(str(r["method"])):
            continue
        config = r.get("settings", {}).get("config") or {}
        scale = float(config.get("costmap_scale", 1.0))
        if first is None:
            first = (scale, k)
        elif first[0] != scale:
            raise ValueError(
                f"results {first[1]} and {k} ran with costmap_scale {first[0]:g} and {scale:g}: "
                "a table compares learned drives of one scale only (keep them in separate "
                "folders)"
            )
    return None if first is None else first[0]


PER_KM: dict[str, str] = {
    "tall_grass_per_km": "tall_grass_distance_m",
    "hidden_risk_per_km": "hidden_risk_distance_m",
}
"""Derived metrics [m/km]: distance over a terrain per km driven autonomously. A longer drive
(a detour, a loop before a take-over) adds distance over every terrain, so the distance alone
mixes where a route goes with how long it is; the share per km is where it goes."""


def metric(result: dict[str, Any], name: str) -> float:
    """A drive's metric (interventions by cause as ``by_cause:<cause>``, a ``PER_KM`` share
    [m/km]); NaN if absent."""
    metrics = result["metrics"]
    if name.startswith("by_cause:"):
        return float(metrics["interventions_by_cause"].get(name.split(":", 1)[1], 0))
    if name in PER_KM:  # a distance per autonomous km [m/km]: the route's share, not its length
        km = float(metrics["autonomous_distance_m"]) / 1000.0
        return float(metrics[PER_KM[name]]) / km if km > 0 else _NO_VALUE
    value = metrics.get(name)
    if name == "distance_per_intervention_m" and value is None:
        value = metrics["autonomous_distance_m"] / max(int(metrics["interventions"]), 1)
    return _NO_VALUE if value is None else float(value)


def drive_groups(
    results: Sequence[dict[str, Any]],
) -> dict[tuple[str, float | None], dict[int, Any]]:
    """(method, nu) -> course -> drive."""
    groups: dict[tuple[str, float | None], dict[int, Any]] = {}
    for r in results:
        groups.setdefault(group_key(r), {})[course_key(r)] = r
    return groups


def _mean_json(values: list[float]) -> dict[str, Any]:
    finite = [v for v in values if np.isfinite(v)]
    if not finite:
        return {"mean": None, "lo": None, "hi": None, "n": 0, "std": 0.0}
    return mean_ci(finite).to_json()


def summarize(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (method, nu): n (courses), course seeds, and per metric of SUMMARY_METRICS and
    per cause (``interventions_by_cause``) the mean, its 95% CI (lo, hi) and the std."""
    rows = []
    for (method, nu), drives in sorted(
        drive_groups(results).items(),
        key=lambda g: method_order({"method": g[0][0], "nu": g[0][1]}),
    ):
        courses = sorted(drives)
        row: dict[str, Any] = {"method": method, "nu": nu, "n": len(courses)}
        row["course_seeds"] = courses
        for name in SUMMARY_METRICS:
            row[name] = _mean_json([metric(drives[c], name) for c in courses])
        row["interventions_by_cause"] = {
            cause: _mean_json([metric(drives[c], f"by_cause:{cause}") for c in courses])
            for cause in CAUSES
        }
        rows.append(row)
    return rows


def paired(
    results: Sequence[dict[str, Any]],
    a: tuple[str, float | None],
    b: tuple[str, float | None],
    name: str,
) -> dict[str, Any] | None:
    """Paired bootstrap of metric ``name`` between groups a and b (a - b) over their shared
    courses (as ``PairedDiff.to_json`` plus the courses), or None if they share none."""
    groups = drive_groups(results)
    da, db = groups.get(a, {}), groups.get(b, {})
    shared = sorted(set(da) & set(db))
    xa = [metric(da[c], name) for c in shared]
    xb = [metric(db[c], name) for c in shared]
    keep = [k for k in range(len(shared)) if np.isfinite(xa[k]) and np.isfinite(xb[k])]
    if not keep:
        return None
    diff = paired_bootstrap([xa[k] for k in keep], [xb[k] for k in keep])
    return diff.to_json() | {"courses": [shared[k] for k in keep]}


def paired_comparisons(results: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every (method, nu) against every baseline present (a baseline against the ones before it
    in ``baselines()`` only), per metric of PAIRED_METRICS."""
    groups = drive_groups(results)
    references = baselines()
    order = list(references)
    out = []
    for baseline in references:
        b = (baseline, None)
        if b not in groups:
            continue
        for a in sorted(groups, key=lambda g: method_order({"method": g[0], "nu": g[1]})):
            if a == b or (a[0] in references and order.index(a[0]) < order.index(baseline)):
                continue  # a baseline is compared with the baselines before it, once
            entry: dict[str, Any] = {"method": a[0], "nu": a[1], "baseline": baseline}
            entry |= {name: paired(results, a, b, name) for name in PAIRED_METRICS}
            out.append(entry)
    return out


def method_order(row: dict[str, Any]) -> tuple[int, float]:
    """Table III's order (rows or result JSONs): the registry's (zero, the occupancy baselines,
    learned by rising nu, oracle, then methods registered since; unregistered ones last)."""
    ranks = registry.names()
    method = str(row["method"])
    return ranks.index(method) if method in ranks else len(ranks), float(row["nu"] or 0.0)


__all__ = [
    "PAIRED_METRICS",
    "SETTINGS_IGNORED",
    "SUMMARY_METRICS",
    "baselines",
    "check_comparable",
    "comparable_settings",
    "course_key",
    "drive_groups",
    "group_key",
    "learned_costmap_scale",
    "method_order",
    "metric",
    "nu_free",
    "paired",
    "paired_comparisons",
    "summarize",
]
