"""Table III: drives summarized per method over the same courses, with paired statistics.

``nav_table(results)`` takes drive JSONs (``NavigationResult.to_json``) and returns:

- ``rows`` (``summarize``): per (method, nu) the courses and, per metric of ``SUMMARY_METRICS``,
  the mean with its 95% bootstrap CI over courses (``riskmap.eval.statistics.mean_ci``).
- ``paired``: every row against every baseline present (the registry's ``baseline`` methods:
  the zero costmap, both occupancy baselines), per metric of ``PAIRED_METRICS``, the mean
  per-course difference with its paired bootstrap CI, over the courses both drove.
- ``findings`` (``navigation_findings``): the paper's claims and the issue's targets, each with
  its numbers: "N% fewer interventions" only where the paired CI excludes 0 and the exact
  sign-flip test rejects no difference at 5% (``PairedDiff.resolved``), else "not resolved";
  the oracle's interventions per course against ``ORACLE_TARGET``; tall-grass and hidden-risk
  distance falling, the same per km driven (``nav_summary.PER_KM``: a longer drive adds
  distance over every terrain, so the distance alone mixes route length with route choice),
  and distance per intervention rising, from the lowest to the highest nu (paired, course by
  course, and how many courses are monotone over every nu).

Drives are compared only when they are comparable (``check_comparable``): one drive per (method,
nu, course), every drive of a world on the same waypoints, and every drive with the same course,
sensor, planner and safety-driver settings, and every learned drive at one ``costmap_scale``
(which the other methods' costmaps ignore). Anything else is refused, naming what differs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from riskmap.costmaps import registry
from riskmap.eval.nav_summary import (
    PAIRED_METRICS,
    SETTINGS_IGNORED,
    SUMMARY_METRICS,
    baselines,
    check_comparable,
    course_key,
    drive_groups,
    group_key,
    learned_costmap_scale,
    method_order,
    metric,
    nu_free,
    paired,
    paired_comparisons,
    summarize,
)
from riskmap.eval.safety import CAUSES
from riskmap.eval.statistics import mean_ci, paired_bootstrap, resolved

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


def _learned_nus(results: Sequence[dict[str, Any]]) -> list[float]:
    return sorted({nu for method, nu in drive_groups(results) if nu is not None})


def _learned_key(results: Sequence[dict[str, Any]]) -> str | None:
    methods = sorted({m for m, nu in drive_groups(results) if nu is not None})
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
    groups = drive_groups(results)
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
    groups = drive_groups(results)
    learned = _learned_key(results)
    reductions: dict[str, Any] = {}
    if learned is not None and (learned, 0.0) in groups:
        for baseline in baselines():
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
            "tall_grass_per_km_falls_with_nu": _trend(results, learned, "tall_grass_per_km", False),
            "hidden_risk_per_km_falls_with_nu": _trend(
                results, learned, "hidden_risk_per_km", False
            ),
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
        "costmap_scale": learned_costmap_scale(results),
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
    """The paper's names: Baseline (occupancy), IRL (CVaR nu), Oracle (true cost), Zero; a
    method's ``nav_label`` (else its label) from the registry."""
    method = registry.find(str(row["method"]))
    if method is None or method.needs_run:
        return f"IRL (CVaR {float(row['nu']):g})"
    name = method.nav_label or method.label
    return f"{name} (CVaR {float(row['nu']):g})" if method.uses_nu else name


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
                baselines()[c["baseline"]],
                str(first["n"]) if first else "0",
                *(_ci(c[m], 2 if m == "interventions" else 0) for m in PAIRED_METRICS),
            ]
        )
    return cells


def _diff_text(d: dict[str, Any], digits: int = 1) -> str:
    p = f", sign-flip p {d['p_sign_flip']:.3g}" if "p_sign_flip" in d else ""
    return f"{d['mean']:+.{digits}f} [{d['lo']:+.{digits}f}, {d['hi']:+.{digits}f}], n {d['n']}{p}"


def _unresolved_why(d: dict[str, Any]) -> str:
    """Why a paired difference is not resolved: its CI holds 0, or the sign-flip test does not
    reject 0 (few courses: every course's sign agreeing is not yet evidence)."""
    if d["n"] >= 2 and resolved(d["lo"], d["hi"]):
        return f"the sign-flip test's p {d['p_sign_flip']:.3g} > 0.05 with {d['n']} courses"
    return "its 95% CI includes 0"


def findings_text(findings: dict[str, Any]) -> list[str]:
    """One sentence per claim of ``navigation_findings``, with its numbers."""
    lines = []
    names = baselines()
    for baseline, r in findings["interventions_cvar0_vs_baseline"].items():
        if r is None:
            continue
        head = (
            f"IRL (CVaR 0) {r['mean_a']:.2f} vs {names[baseline]} {r['mean_b']:.2f} "
            f"interventions per course (paired difference {_diff_text(r, 2)})"
        )
        if not r["resolved"]:
            lines.append(f"{head}: the difference is not resolved ({_unresolved_why(r)})")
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
    for key, what, unit in (
        ("tall_grass_falls_with_nu", "tall-grass distance falls as nu rises", "m"),
        ("hidden_risk_falls_with_nu", "hidden-risk distance falls as nu rises", "m"),
        ("tall_grass_per_km_falls_with_nu", "tall grass per km driven falls as nu rises", "m/km"),
        ("hidden_risk_per_km_falls_with_nu", "hidden risk per km driven falls as nu rises", "m/km"),
        ("distance_per_intervention_grows_with_nu", "distance per intervention grows with nu", "m"),
    ):
        trend = findings.get(key)
        if trend is None:
            continue
        values = ", ".join(
            f"{v:.0f} {unit} (nu {nu:g})" for v, nu in zip(trend["mean"], trend["nu"], strict=True)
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
        "Mean [95% CI] over courses; distance and exposure exclude tele-operated moves."
        + _scale_note(table.get("costmap_scale")),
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


def _scale_note(scale: float | None) -> str:
    """The sentence naming the learned rows' ``costmap_scale`` (none at 1 or without them)."""
    if scale is None or scale == 1.0:
        return ""
    return f" The learned rows' costmaps are scaled by {scale:g} (costmap_scale)."


__all__ = [
    "ORACLE_TARGET",
    "PAIRED_HEADER",
    "PAIRED_METRICS",
    "PAPER_INTERVENTION_REDUCTION",
    "PAPER_TABLE_III",
    "SETTINGS_IGNORED",
    "SUMMARY_METRICS",
    "TABLE_III_HEADER",
    "baselines",
    "check_comparable",
    "course_key",
    "drive_groups",
    "findings_text",
    "group_key",
    "learned_costmap_scale",
    "method_label",
    "method_order",
    "metric",
    "nav_table",
    "navigation_findings",
    "nu_free",
    "paired",
    "paired_comparisons",
    "paired_rows",
    "render_markdown",
    "summarize",
    "table_three",
]
