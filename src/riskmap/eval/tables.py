"""The paper's Table I (MHD to the expert per method) and Table II (training time per sample),
as pure functions from JSON data to a JSON-ready dict, and its Markdown rendering.

Inputs are plain dicts:

- an *evaluation*: an ``EvaluationResult`` (``riskmap.eval.offline``) or its JSON
  (``to_json``, ``riskmap evaluate``), read into the record (``typed``) and used by its fields;
  for a learned method its ``settings`` carry ``model`` (the run's model kind), ``train_seed``
  and ``run``;
- a *run*: ``{"path": str, "model": str, "algo": str, "seed": int | None, "log": [entries]}``,
  where the entries are the run's ``log.jsonl`` lines (each with ``ms_per_sample``) and ``algo``
  is ``"vi"`` for the value-iteration baseline, anything else (default ``"maxent_mppi"``) ours.

Table I's rows come from the method registry (``riskmap.eval.table_one``: one row per
registered method, the learned method one per model kind); this module adds Table II, the
findings (``results``) and the Markdown.

Spreads across seeds are sample standard deviations (ddof 1); a row with one seed has none.
Every Table I row also has a 95% bootstrap interval of its mean MHD (over training seeds and test
samples, ``riskmap.eval.statistics``), and each learned row a paired difference against the zero
costmap and the occupancy baselines on the same sample ids: an improvement is claimed only where
that interval excludes 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import PurePath
from typing import Any

import numpy as np

from riskmap.costmaps import registry
from riskmap.eval.table_one import (
    LEARNED_ROWS,
    NU_TOLERANCE,
    SUPERVISED_LABEL,
    VI_ALGO,
    Evaluation,
    learned_rows,
    model_order,
    paired_references,
    row_label,
    row_of,
    rows_using_nu,
    same_nu,
    table_one,
    table_one_rows,
    typed,
)

PAPER_MHD_REDUCTION = 0.44
"""The paper's Table I: its best approximator's MHD reduction vs occupancy (fraction)."""

PAPER_TABLE_ONE_MHD_M: dict[str, tuple[float, float]] = {
    "occupancy": (3.220, 0.027),
    "linear": (1.847, 0.033),
    "linear_sigmoid": (1.955, 0.046),
    "resnet": (1.973, 0.022),
    "resnet_sigmoid": (1.794, 0.033),
}
"""The paper's Table I: (mean, std) MHD [m] over three seeds, on its real ATV data (no oracle)."""

PAPER_SECONDS_PER_SAMPLE: dict[str, float] = {
    "ours": 0.3,
    "Zhu et al. 2020 (value iteration, kinematics)": 0.9,
    "Zhang et al. 2018 (value iteration on a grid)": 2.0,
}
"""The paper's Table II [s per training sample]."""


def table_two(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Table II: training time per sample [s], ours per model kind vs value iteration.

    A run's time is the mean ``ms_per_sample`` of its log's epochs after the first (the first
    includes compiling the MPPI kernel) or its only epoch; rows give mean +- std over runs.
    """
    ours: dict[str, list[dict[str, Any]]] = {}
    vi: list[dict[str, Any]] = []
    notes: list[str] = []
    for run in runs:
        if run_seconds_per_sample(run) is None:
            notes.append(f"{run.get('path', 'a run')}: no ms_per_sample in its log; left out")
            continue
        if run.get("algo") == VI_ALGO:
            vi.append(run)
        else:
            ours.setdefault(str(run.get("model", "unknown")), []).append(run)
    rows = [
        _table_two_row(f"ours ({model})", "ours", members, kinematics=True, dynamics=True)
        for model, members in sorted(ours.items(), key=lambda item: model_order(item[0]))
    ]
    rows.append(_table_two_row("value iteration", "vi", vi, kinematics=False, dynamics=False))
    if not ours:
        notes.append("no run of ours with a training log: its row is missing")
    return {"rows": rows, "notes": notes}


def results(table_1: dict[str, Any]) -> dict[str, Any]:
    """The headline numbers from Table I: the best IRL approximator's MHD reduction vs
    occupancy, the fraction of the occupancy-to-oracle gap it closes, and the paper's 44% target.
    """
    rows = {row["method"]: row for row in table_1["rows"]}
    learned = [rows[k] for k in learned_rows() if rows[k]["mean_m"] is not None]
    occupancy = rows["occupancy"]["mean_m"]
    oracle = rows["oracle"]["mean_m"]
    zero = rows["zero"]["mean_m"] if "zero" in rows else None
    paired = {(p["method"], p["reference"]): p for p in table_1.get("paired", [])}
    out: dict[str, Any] = {
        "best_method": None,
        "best_mean_m": None,
        "occupancy_mean_m": occupancy,
        "oracle_mean_m": oracle,
        "reduction_vs_occupancy": None,
        "gap_closed": None,
        "paper_reduction": PAPER_MHD_REDUCTION,
        "target_met": None,
        "zero_mean_m": zero,
        "headroom_zero_over_oracle": (
            zero / oracle if zero is not None and oracle is not None and oracle > 0 else None
        ),
        "gap_closed_zero_to_oracle": None,
        "claims": {},
        "statements": [],
    }
    statements: list[str] = out["statements"]
    headroom = table_1.get("headroom")
    if zero is not None and oracle is not None:
        ratio = out["headroom_zero_over_oracle"]
        statements.append(
            f"headroom: the zero costmap (goal cost only) {zero:.3f} m vs the oracle "
            f"{oracle:.3f} m"
            + (f" ({ratio:.2f}x)" if ratio is not None else "")
            + (f"; {_interval_phrase(headroom)}" if headroom is not None else "")
        )
    if not learned or occupancy is None:
        missing = [
            name
            for name, absent in (
                ("an IRL approximator", not learned),
                ("occupancy", occupancy is None),
            )
            if absent
        ]
        statements.append(f"cannot compare: no evaluation of {' or '.join(missing)}")
        return out
    best = min(learned, key=lambda row: row["mean_m"])
    out["best_method"], out["best_mean_m"] = best["method"], best["mean_m"]
    for key, pair in paired.items():
        out["claims"][f"{key[0]} vs {key[1]}"] = pair["claim"]
    if occupancy <= 0:
        statements.append(f"occupancy's mean MHD is {occupancy:.3f} m: no reduction to compute")
        return out
    reduction = 1.0 - best["mean_m"] / occupancy
    out["reduction_vs_occupancy"] = reduction
    versus = paired.get((best["method"], "occupancy"))
    significant = versus is None or versus["claim"] == "improvement"
    out["target_met"] = reduction >= PAPER_MHD_REDUCTION and significant
    if reduction < PAPER_MHD_REDUCTION:
        verdict = f"MISSES (short by {100 * (PAPER_MHD_REDUCTION - reduction):.1f} points)"
    elif not significant:
        verdict = "MISSES (its paired 95% CI holds 0)"
    else:
        verdict = "meets"
    statements.append(
        f"best IRL approximator: {best['method']} at {best['mean_m']:.3f} m vs occupancy "
        f"{occupancy:.3f} m: MHD reduction {100 * reduction:.1f}%, which {verdict} the paper's "
        f">= {100 * PAPER_MHD_REDUCTION:.0f}% target ({_seeds_phrase(best)})"
    )
    for reference in paired_references():
        pair = paired.get((best["method"], reference))
        if pair is not None:
            statements.append(paired_statement(pair))
    floor = paired.get((best["method"], "zero"))
    out["beats_floor"] = None if floor is None else floor["claim"] == "improvement"
    if floor is not None and not out["beats_floor"]:
        statements.append(
            f"{best['method']} is not shown better than the zero costmap (the floor, which knows "
            f"no terrain): what it gains over occupancy is not evidence of learned terrain cost"
        )
    measurable = headroom is None or headroom["claim"] == "worse"  # zero worse than oracle
    if zero is not None and oracle is not None and zero - oracle > 0 and measurable:
        closed = (zero - best["mean_m"]) / (zero - oracle)
        out["gap_closed_zero_to_oracle"] = closed
        statements.append(
            f"{best['method']} closes {100 * closed:.0f}% of the zero-to-oracle gap "
            f"({zero:.3f} m -> {oracle:.3f} m)"
        )
    elif zero is not None and oracle is not None:
        statements.append(
            f"the oracle ({oracle:.3f} m) is not measurably better than the zero costmap "
            f"({zero:.3f} m): this split leaves no headroom, so the share of the zero-to-oracle "
            f"gap closed is not computed"
        )
    statements += _truth_statements(rows, best)
    fixed = rows["occupancy_fixed"]["mean_m"]
    out["occupancy_fixed_mean_m"] = fixed
    out["reduction_vs_occupancy_fixed"] = None
    if fixed is not None and fixed > 0:
        out["reduction_vs_occupancy_fixed"] = 1.0 - best["mean_m"] / fixed
        statements.append(
            f"against the authors' fixed 0.5 m baseline ({fixed:.3f} m): MHD reduction "
            f"{100 * out['reduction_vs_occupancy_fixed']:.1f}%"
        )
    if oracle is None:
        statements.append("no oracle evaluation: the gap to the ceiling is not computed")
    elif occupancy - oracle <= 0:
        statements.append(
            f"the oracle ({oracle:.3f} m) is not better than occupancy ({occupancy:.3f} m) "
            f"here: the fraction of the gap closed is undefined"
        )
    else:
        gap = (occupancy - best["mean_m"]) / (occupancy - oracle)
        out["gap_closed"] = gap
        statements.append(
            f"{best['method']} closes {100 * gap:.0f}% of the occupancy-to-oracle gap "
            f"({occupancy:.3f} m -> oracle {oracle:.3f} m)"
        )
        if gap > 1.0:
            statements.append(
                "above 100%: on this test split the learner's plans are closer to the expert "
                "than the oracle's. The expert routes on the true cost times a per-run taste "
                "field, around grown lethal cells, with its own planner; MPPI on the true cost "
                "alone does not reproduce that, so the oracle is a reference, not a strict "
                "ceiling"
            )
    return out


def paired_statement(pair: dict[str, Any]) -> str:
    """One paired comparison in words; an improvement only where its interval excludes 0."""
    low, high = pair["ci95_m"]
    interval = f"[{low:+.3f}, {high:+.3f}]" if low is not None else "[n/a]"
    head = (
        f"{pair['method']} - {row_label(pair['reference'])}: {pair['difference_m']:+.3f} m, "
        f"paired 95% CI {interval} over {pair['samples']} test samples"
    )
    if pair["claim"] == "improvement":
        return f"{head}: an improvement (the CI excludes 0)"
    if pair["claim"] == "worse":
        return f"{head}: worse (the CI excludes 0)"
    return f"{head}: the CI holds 0, so no improvement is claimed"


def _interval_phrase(pair: dict[str, Any]) -> str:
    low, high = pair["ci95_m"]
    interval = f"[{low:+.3f}, {high:+.3f}]" if low is not None else "[n/a]"
    return f"zero - oracle {pair['difference_m']:+.3f} m, paired 95% CI {interval}"


def build_tables(
    evaluations: Sequence[Evaluation], runs: Sequence[dict[str, Any]], nu: float = 0.0
) -> dict[str, Any]:
    """Both tables and the results, as JSON-ready data (``render_markdown`` draws them).

    A run of ours with no learned evaluation at ``nu`` beside it (an evaluation whose
    ``source`` lies in the run's folder) gets a note saying so.
    """
    records = [typed(e) for e in evaluations]
    first = table_one(records, nu)
    evaluated = {
        str(PurePath(e.source).parent)
        for e in records
        if _trained(e.method) and e.source and same_nu(e, nu)
    }
    for run in runs:
        if run.get("algo") != VI_ALGO and str(run.get("path")) not in evaluated:
            first["notes"].append(
                f"run {run.get('path')} has no evaluation at nu = {nu:g}: run "
                f"riskmap evaluate --run {run.get('path')} --nu {nu:g}"
            )
    return {
        "table_1": first,
        "table_2": table_two(runs),
        "results": results(first),
        "paper": {
            "table_1_mhd_m": {k: list(v) for k, v in PAPER_TABLE_ONE_MHD_M.items()},
            "table_1_mhd_reduction": PAPER_MHD_REDUCTION,
            "table_2_seconds_per_sample": PAPER_SECONDS_PER_SAMPLE,
        },
    }


def _trained(method: str) -> bool:
    """Whether evaluations of ``method`` come from a run folder (``Method.needs_run``)."""
    found = registry.find(method)
    return found is not None and found.needs_run


def render_markdown(tables: dict[str, Any]) -> str:
    """Markdown of ``build_tables`` output: Table I, results, Table II, and their notes."""
    first, second, res = tables["table_1"], tables["table_2"], tables["results"]
    lines = [
        f"## Table I: MHD to the expert on the test split (nu = {first['nu']:g})",
        "",
        "| method | MHD [m], mean +- std over seeds | 95% CI [m] | seeds | test samples | "
        "per-sample std [m] | truth Spearman | lethal AUROC | paper [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in first["rows"]:
        paper = PAPER_TABLE_ONE_MHD_M.get(row["method"])
        paper_cell = f"{paper[0]:.3f} +- {paper[1]:.3f}" if paper else "-"
        label = row_label(row["method"])
        if row["mean_m"] is None:
            lines.append(f"| {label} | not evaluated | - | 0 | - | - | - | - | {paper_cell} |")
            continue
        spread = f"{row['std_m']:.3f}" if row["std_m"] is not None else "n/a"
        low, high = row["ci95_m"]
        interval = f"[{low:.3f}, {high:.3f}]" if low is not None else "n/a"
        truth = row.get("truth") or {}
        lines.append(
            f"| {label} | {row['mean_m']:.3f} +- {spread} | {interval} | {row['seeds']} | "
            f"{row['samples']} | {row['per_sample_std_m']:.3f} | "
            f"{_number(truth.get('spearman'))} | {_number(truth.get('auroc_lethal'))} | "
            f"{paper_cell} |"
        )
    lines += [
        "",
        "Paper (Table I, real ATV data, no oracle row): the best IRL approximator (resnet "
        "sigmoid, 1.794 m) reduces MHD by 44% vs occupancy (3.220 m). Seeds are "
        "training seeds for the learned rows and evaluation files for the others; "
        "the std over seeds is n/a with one seed. The 95% CI is a bootstrap over training "
        "seeds and test samples. Truth columns: mean over test samples of the Spearman "
        "correlation of cost with the true cost (interior non-lethal cells) and of the AUROC of "
        "lethal cells; '-' where undefined (a constant costmap) or not measured. The supervised "
        "row is fit on the training split's true cost, which IRL never sees: a ceiling of what "
        "one cell's features say, not a competitor.",
        *(f"- {note}" for note in first["notes"]),
        "",
        "### Paired differences (learned minus reference, same test samples)",
        "",
        *(f"- {paired_statement(pair)}" for pair in first.get("paired", [])),
        *([] if first.get("paired") else ["- none: no learned row beside a zero or occupancy row"]),
        "",
        "### Results",
        "",
        *(f"- {statement}" for statement in res["statements"]),
        "",
        "## Table II: training time per sample",
        "",
        "| method | s per sample, mean +- std over runs | runs | kinematics | dynamics |",
        "|---|---|---|---|---|",
    ]
    for row in second["rows"]:
        if row["seconds_per_sample"] is None:
            value = "not measured"
        else:
            spread = f"{row['std_s']:.3g}" if row["std_s"] is not None else "n/a"
            value = f"{row['seconds_per_sample']:.3g} +- {spread}"
        lines.append(
            f"| {row['method']} | {value} | {row['runs']} | {_yes(row['kinematics'])} | "
            f"{_yes(row['dynamics'])} |"
        )
    lines += [
        "",
        "Paper (Table II): ours 0.3 s per sample (kinematics yes, dynamics yes) vs 0.9 s "
        "(Zhu et al., kinematics yes, dynamics no) and 2.0 s (Zhang et al., no, no). riskmap's "
        "value-iteration baseline is on the 8-connected grid (no kinematics, no dynamics). "
        "Times are as each run logged them (ms_per_sample of its training log, epochs after "
        "the first), on the machine that trained it.",
        *(f"- {note}" for note in second["notes"]),
        "",
    ]
    return "\n".join(lines)


def run_seconds_per_sample(run: dict[str, Any]) -> float | None:
    """A run's training time per sample [s]: mean over its epochs after the first (or its only
    epoch) of ``ms_per_sample``; None if its log holds none."""
    values = [
        float(entry["ms_per_sample"])
        for entry in run.get("log", [])
        if isinstance(entry.get("ms_per_sample"), int | float)
        and math.isfinite(entry["ms_per_sample"])
    ]
    if not values:
        return None
    kept = values[1:] if len(values) > 1 else values
    return float(np.mean(kept)) / 1e3


def _truth_statements(rows: dict[str, dict[str, Any]], best: dict[str, Any]) -> list[str]:
    """The best learned row's truth metrics beside occupancy's and the supervised ceiling's."""
    truth = best.get("truth") or {}
    if truth.get("spearman") is None and truth.get("auroc_lethal") is None:
        return []
    parts = [
        f"{best['method']} against the truth: Spearman {_number(truth.get('spearman'))}, "
        f"lethal AUROC {_number(truth.get('auroc_lethal'))}"
    ]
    for key in ("occupancy", "supervised"):
        other = rows.get(key, {}).get("truth") or {}
        if other:
            parts.append(
                f"{row_label(key)}: Spearman {_number(other.get('spearman'))}, lethal AUROC "
                f"{_number(other.get('auroc_lethal'))}"
            )
    ceiling = (rows.get("supervised", {}).get("truth") or {}).get("spearman")
    statement = "; ".join(parts)
    if ceiling and truth.get("spearman") is not None:
        statement += f" ({truth['spearman'] / ceiling:.2f}x the ceiling's Spearman)"
    return [statement]


def _number(value: float | None) -> str:
    return f"{value:.3f}" if value is not None else "-"


def _table_two_row(
    label: str, algo: str, members: list[dict[str, Any]], kinematics: bool, dynamics: bool
) -> dict[str, Any]:
    values = [v for v in (run_seconds_per_sample(r) for r in members) if v is not None]
    return {
        "method": label,
        "algo": algo,
        "seconds_per_sample": float(np.mean(values)) if values else None,
        "std_s": float(np.std(values, ddof=1)) if len(values) > 1 else None,
        "runs": len(values),
        "kinematics": kinematics,
        "dynamics": dynamics,
        "sources": [str(r.get("path", "")) for r in members],
    }


def _seeds_phrase(row: dict[str, Any]) -> str:
    count = row["seeds"]
    return f"{count} seed" if count == 1 else f"{count} seeds"


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


__all__ = [
    "LEARNED_ROWS",
    "NU_TOLERANCE",
    "PAPER_MHD_REDUCTION",
    "PAPER_SECONDS_PER_SAMPLE",
    "PAPER_TABLE_ONE_MHD_M",
    "SUPERVISED_LABEL",
    "VI_ALGO",
    "build_tables",
    "learned_rows",
    "paired_references",
    "paired_statement",
    "render_markdown",
    "results",
    "row_label",
    "row_of",
    "rows_using_nu",
    "run_seconds_per_sample",
    "table_one",
    "table_one_rows",
    "table_two",
]
