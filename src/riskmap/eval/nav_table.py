"""Table III: drives summarized per method over the same courses, with paired statistics.

``nav_table(results)`` takes drive JSONs (``NavigationResult.to_json``) and returns:

- ``rows`` (``summarize``): per (method, nu) the courses and, per metric of ``SUMMARY_METRICS``,
  the mean with its 95% Student-t CI over courses (``riskmap.eval.nav_stats.mean_ci``).
- ``paired``: every row against every baseline present (``BASELINES``: the zero costmap, both
  occupancy baselines), per metric of ``PAIRED_METRICS``, the mean per-course difference with its
  paired bootstrap CI, over the courses both drove.
- ``findings`` (``navigation_findings``): the paper's claims and the issue's targets, each with
  its numbers: "N% fewer interventions" only where the paired CI excludes 0, else "not resolved";
  the oracle's interventions per course against ``ORACLE_TARGET``; tall-grass and hidden-risk
  distance falling, and distance per intervention rising, from the lowest to the highest nu
  (paired, course by course, and how many courses are monotone over every nu).

Drives are compared only when they are comparable (``check_comparable``): one drive per (method,
nu, course), every drive of a world on the same waypoints, and every drive with the same course,
sensor, planner and safety-driver settings. Anything else is refused, naming what differs.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from riskmap.eval.nav_stats import mean_ci, paired_bootstrap
from riskmap.eval.safety import CAUSES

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
NU_FREE: tuple[str, ...] = ("zero", "occupancy", "occupancy_fixed", "oracle")
"""Methods that ignore nu."""
BASELINES: dict[str, str] = {
    "zero": "Zero costmap (goal only)",
    "occupancy": "Baseline (occupancy, fitted)",
    "occupancy_fixed": "Baseline (occupancy, 0.5 m)",
}
"""The baselines every row is compared against (the floor; the occupancy threshold fit on the
training split; the authors' fixed 0.5 m) and their Table III names."""
ORACLE_TARGET = 0.5
"""Most interventions per course the oracle (true cost) may need: else the stack, not the
costmap, bounds Table III."""
PAPER_TABLE_III: dict[str, tuple[float, float, int]] = {
    "Baseline": (1465.0, 3.21, 7),
    "IRL (CVaR -0.9)": (1482.0, 3.25, 4),
    "IRL (CVaR 0.0)": (1498.0, 3.29, 3),
    "IRL (CVaR 0.9)": (1592.0, 3.14, 4),
}
"""The paper's Table III on its 1.6 km course: (autonomous distance [m], speed [m/s],
interventions) per method, on its real ATV."""
PAPER_INTERVENTION_REDUCTION = 1.0 - 3.0 / 7.0
"""IRL at CVaR 0 vs the occupancy baseline in the paper: 3 interventions vs 7 (57% fewer)."""
SETTINGS_IGNORED: tuple[str, ...] = ("threads",)
"""Fields of a drive's resolved config (``settings.config``) that may differ between drives of
one table (they do not change what is driven); every other field must agree."""
_NO_VALUE = float("nan")


def group_key(result: dict[str, Any]) -> tuple[str, float | None]:
    """(method, nu) of a drive; nu None for the methods that ignore it."""
    method = str(result["method"])
    return method, None if method in NU_FREE else float(result["nu"])


def course_key(result: dict[str, Any]) -> int:
    """The course a drive drove (its world seed: one course per world)."""
    return int(result["course"]["world_seed"])


def check_comparable(results: Sequence[dict[str, Any]]) -> None:
    """ValueError unless the drives can share one table (see the module docstring)."""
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
        compared = {p: v for p, v in config.items() if p not in SETTINGS_IGNORED}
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


def metric(result: dict[str, Any], name: str) -> float:
    """A drive's metric (interventions by cause as ``by_cause:<cause>``); NaN if absent."""
    metrics = result["metrics"]
    if name.startswith("by_cause:"):
        return float(metrics["interventions_by_cause"].get(name.split(":", 1)[1], 0))
    value = metrics.get(name)
    if name == "distance_per_intervention_m" and value is None:
        value = metrics["autonomous_distance_m"] / max(int(metrics["interventions"]), 1)
    return _NO_VALUE if value is None else float(value)


def _groups(results: Sequence[dict[str, Any]]) -> dict[tuple[str, float | None], dict[int, Any]]:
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
        _groups(results).items(), key=lambda g: method_order({"method": g[0][0], "nu": g[0][1]})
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
    groups = _groups(results)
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
    in ``BASELINES`` only), per metric of PAIRED_METRICS."""
    groups = _groups(results)
    order = list(BASELINES)
    out = []
    for baseline in BASELINES:
        b = (baseline, None)
        if b not in groups:
            continue
        for a in sorted(groups, key=lambda g: method_order({"method": g[0], "nu": g[1]})):
            if a == b or (a[0] in BASELINES and order.index(a[0]) < order.index(baseline)):
                continue  # a baseline is compared with the baselines before it, once
            entry: dict[str, Any] = {"method": a[0], "nu": a[1], "baseline": baseline}
            entry |= {name: paired(results, a, b, name) for name in PAIRED_METRICS}
            out.append(entry)
    return out


def method_order(row: dict[str, Any]) -> tuple[int, float]:
    """Table III's order (rows or result JSONs): zero, the occupancy baselines, learned by rising
    nu, oracle."""
    ranks = {"zero": 0, "occupancy": 1, "occupancy_fixed": 2, "learned": 3, "oracle": 4}
    return ranks.get(str(row["method"]), 3), float(row["nu"] or 0.0)


def _learned_nus(results: Sequence[dict[str, Any]]) -> list[float]:
    return sorted({nu for method, nu in _groups(results) if nu is not None})


def _learned_key(results: Sequence[dict[str, Any]]) -> str | None:
    methods = sorted({m for m, nu in _groups(results) if nu is not None})
    return methods[0] if methods else None


def _reduction(results: Sequence[dict[str, Any]], method: str, nu: float, baseline: str) -> Any:
    diff = paired(results, (method, nu), (baseline, None), "interventions")
    if diff is None:
        return None
    fewer = None if diff["relative"] is None else -diff["relative"]
    return diff | {
        "fewer_fraction": fewer,
        "target_fraction": PAPER_INTERVENTION_REDUCTION,
        "met": bool(
            diff["resolved"]
            and diff["hi"] < 0
            and fewer is not None
            and fewer >= PAPER_INTERVENTION_REDUCTION - 1e-9
        ),
    }


def _trend(
    results: Sequence[dict[str, Any]], method: str, name: str, rising: bool
) -> dict[str, Any] | None:
    """Metric ``name`` from the lowest to the highest nu of ``method``, paired by course."""
    groups = _groups(results)
    nus = [nu for m, nu in groups if m == method and nu is not None]
    if len(nus) < 2:
        return None
    nus.sort()
    shared = sorted(set.intersection(*(set(groups[(method, nu)]) for nu in nus)))
    if not shared:
        return None
    values = np.array(
        [[metric(groups[(method, nu)][c], name) for nu in nus] for c in shared]
    )  # [courses, nus]
    steps = np.diff(values, axis=1)
    monotone = np.all(steps >= 0, axis=1) if rising else np.all(steps <= 0, axis=1)
    end = paired_bootstrap(values[:, -1], values[:, 0])
    met = end.resolved and (end.lo > 0 if rising else end.hi < 0)
    return {
        "nu": nus,
        "courses": shared,
        "mean": values.mean(axis=0).tolist(),
        "per_course": values.tolist(),
        "monotone_courses": int(monotone.sum()),
        "end_difference": end.to_json(),
        "met": bool(met),
    }


def navigation_findings(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The claims checked on drive JSONs, each with its numbers (see the module docstring)."""
    groups = _groups(results)
    learned = _learned_key(results)
    reductions: dict[str, Any] = {}
    if learned is not None and (learned, 0.0) in groups:
        for baseline in BASELINES:
            if (baseline, None) in groups:
                reductions[baseline] = _reduction(results, learned, 0.0, baseline)
    oracle = None
    if ("oracle", None) in groups:
        drives = groups[("oracle", None)]
        counts = [metric(drives[c], "interventions") for c in sorted(drives)]
        summary = mean_ci(counts)
        oracle = summary.to_json() | {
            "target": ORACLE_TARGET,
            "met": summary.mean <= ORACLE_TARGET,
            "by_cause": {
                cause: float(np.mean([metric(d, f"by_cause:{cause}") for d in drives.values()]))
                for cause in CAUSES
            },
        }
    trends: dict[str, Any] = {}
    if learned is not None:
        trends = {
            "tall_grass_falls_with_nu": _trend(results, learned, "tall_grass_distance_m", False),
            "hidden_risk_falls_with_nu": _trend(results, learned, "hidden_risk_distance_m", False),
            "distance_per_intervention_grows_with_nu": _trend(
                results, learned, "distance_per_intervention_m", True
            ),
        }
    return {"interventions_cvar0_vs_baseline": reductions, "oracle": oracle, **trends}


def nav_table(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rows, paired comparisons and findings of drive JSONs (checked comparable first)."""
    check_comparable(results)
    return {
        "rows": summarize(results),
        "paired": paired_comparisons(results),
        "findings": navigation_findings(results),
    }


TABLE_III_HEADER: tuple[str, ...] = (
    "Method",
    "courses",
    "Interventions",
    "obstacle / hidden rock / missed / stuck",
    "Auto. dist. [m]",
    "Auto. speed [m/s]",
    "True cost / km",
    "Tall grass [m]",
    "Hidden risk [m]",
    "Closest lethal [m]",
    "Dist. / intervention [m]",
)
"""Table III's columns (each a mean with its 95% CI over courses)."""
PAIRED_HEADER: tuple[str, ...] = (
    "Method",
    "vs",
    "courses",
    "Δ interventions",
    "Δ true cost / km",
    "Δ tall grass [m]",
    "Δ hidden risk [m]",
)
"""Columns of the paired table (row - baseline, mean [95% paired bootstrap CI])."""


def method_label(row: dict[str, Any]) -> str:
    """The paper's names: Baseline (occupancy), IRL (CVaR nu), Oracle (true cost), Zero."""
    if row["method"] in BASELINES:
        return BASELINES[row["method"]]
    if row["method"] == "oracle":
        return "Oracle (true cost)"
    return f"IRL (CVaR {float(row['nu']):g})"


def _ci(stat: dict[str, Any] | None, digits: int) -> str:
    """mean [lo, hi] (mean alone without an interval; "n/a" without a value)."""
    if stat is None or stat.get("mean") is None:
        return "n/a"
    text = f"{stat['mean']:.{digits}f}"
    if stat.get("lo") is not None:
        text += f" [{stat['lo']:.{digits}f}, {stat['hi']:.{digits}f}]"
    return text


def table_three(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """Table III's cells (``TABLE_III_HEADER``) in the paper's order."""
    cells = []
    for r in sorted(rows, key=method_order):
        causes = r["interventions_by_cause"]
        cells.append(
            [
                method_label(r),
                str(r["n"]),
                _ci(r["interventions"], 2),
                " / ".join(f"{causes[c]['mean']:.2f}" for c in CAUSES),
                _ci(r["autonomous_distance_m"], 0),
                _ci(r["autonomous_speed_mps"], 2),
                _ci(r["true_cost_per_km"], 0),
                _ci(r["tall_grass_distance_m"], 0),
                _ci(r["hidden_risk_distance_m"], 0),
                _ci(r["min_lethal_distance_m"], 2),
                _ci(r["distance_per_intervention_m"], 0),
            ]
        )
    return cells


def paired_rows(comparisons: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The paired table's cells (``PAIRED_HEADER``)."""
    cells = []
    for c in comparisons:
        first = next((c[m] for m in PAIRED_METRICS if c[m] is not None), None)
        cells.append(
            [
                method_label(c),
                BASELINES[c["baseline"]],
                str(first["n"]) if first else "0",
                *(_ci(c[m], 2 if m == "interventions" else 0) for m in PAIRED_METRICS),
            ]
        )
    return cells


def _diff_text(d: dict[str, Any], digits: int = 1) -> str:
    return f"{d['mean']:+.{digits}f} [{d['lo']:+.{digits}f}, {d['hi']:+.{digits}f}], n {d['n']}"


def findings_text(findings: dict[str, Any]) -> list[str]:
    """One sentence per claim of ``navigation_findings``, with its numbers."""
    lines = []
    for baseline, r in findings["interventions_cvar0_vs_baseline"].items():
        if r is None:
            continue
        head = (
            f"IRL (CVaR 0) {r['mean_a']:.2f} vs {BASELINES[baseline]} {r['mean_b']:.2f} "
            f"interventions per course (paired difference {_diff_text(r, 2)})"
        )
        if not r["resolved"]:
            lines.append(f"{head}: the difference is not resolved (its 95% CI includes 0)")
            continue
        if r["hi"] < 0 and r["fewer_fraction"] is not None:
            verdict = "met" if r["met"] else "NOT met"
            lines.append(
                f"{head}: {100 * r['fewer_fraction']:.0f}% fewer interventions (95% CI "
                f"{100 * -r['relative_hi']:.0f}% to {100 * -r['relative_lo']:.0f}%; paper "
                f"{100 * r['target_fraction']:.0f}%: target {verdict})"
            )
        else:
            lines.append(f"{head}: more interventions than the baseline")
    oracle = findings.get("oracle")
    if oracle is not None:
        causes = ", ".join(f"{c} {v:.2f}" for c, v in oracle["by_cause"].items())
        ci = f" [{oracle['lo']:.2f}, {oracle['hi']:.2f}]" if oracle["lo"] is not None else ""
        lines.append(
            f"Oracle: {oracle['mean']:.2f}{ci} interventions per course over {oracle['n']} "
            f"courses ({causes}); target <= {oracle['target']}: "
            f"{'met' if oracle['met'] else 'NOT met'}"
        )
    for key, what in (
        ("tall_grass_falls_with_nu", "tall-grass distance falls as nu rises"),
        ("hidden_risk_falls_with_nu", "hidden-risk distance falls as nu rises"),
        ("distance_per_intervention_grows_with_nu", "distance per intervention grows with nu"),
    ):
        trend = findings.get(key)
        if trend is None:
            continue
        values = ", ".join(
            f"{v:.0f} m (nu {nu:g})" for v, nu in zip(trend["mean"], trend["nu"], strict=True)
        )
        end = trend["end_difference"]
        verdict = "yes" if trend["met"] else ("not resolved" if not end["resolved"] else "no")
        lines.append(
            f"{what}: {verdict} ({values}; nu {trend['nu'][-1]:g} - nu {trend['nu'][0]:g} "
            f"paired {_diff_text(end, 0)}; monotone on {trend['monotone_courses']} of "
            f"{len(trend['courses'])} courses)"
        )
    return lines


def render_markdown(table: dict[str, Any]) -> str:
    """Table III, the paired table, the paper's numbers and the findings, in Markdown."""
    lines = [
        "| " + " | ".join(TABLE_III_HEADER) + " |",
        "|" + "---|" * len(TABLE_III_HEADER),
        *("| " + " | ".join(cells) + " |" for cells in table_three(table["rows"])),
        "",
        "Mean [95% CI] over courses; distance and exposure exclude tele-operated moves.",
        "",
        "| " + " | ".join(PAIRED_HEADER) + " |",
        "|" + "---|" * len(PAIRED_HEADER),
        *("| " + " | ".join(cells) + " |" for cells in paired_rows(table["paired"])),
        "",
        "Row minus baseline, course by course: mean [95% paired bootstrap CI].",
        "",
        "Paper (real ATV, one 1.6 km course): "
        + "; ".join(
            f"{name} {d:.0f} m, {v:.2f} m/s, {n} interventions"
            for name, (d, v, n) in PAPER_TABLE_III.items()
        ),
        "",
        *(f"- {line}" for line in findings_text(table["findings"])),
    ]
    return "\n".join(lines)


__all__ = [
    "BASELINES",
    "NU_FREE",
    "ORACLE_TARGET",
    "PAIRED_HEADER",
    "PAIRED_METRICS",
    "PAPER_INTERVENTION_REDUCTION",
    "PAPER_TABLE_III",
    "SUMMARY_METRICS",
    "TABLE_III_HEADER",
    "check_comparable",
    "findings_text",
    "method_label",
    "method_order",
    "nav_table",
    "navigation_findings",
    "paired",
    "paired_comparisons",
    "paired_rows",
    "render_markdown",
    "summarize",
    "table_three",
]
