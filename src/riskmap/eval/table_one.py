"""Table I's rows (MHD to the expert per method, a 95% bootstrap interval each) and the paired
differences of each learned row against the baselines, from evaluation JSON dicts.

The rows are the method registry's (``riskmap.costmaps.registry``): each method's
``Method.rows`` in registry order (the learned method one row per model kind), so a registered
method gets its row with no edit here. ``riskmap.eval.tables`` builds the findings and the
Markdown on top.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from riskmap.costmaps import registry
from riskmap.costmaps.registry import LEARNED_ROWS, SUPERVISED_LABEL
from riskmap.eval.offline import EvaluationResult
from riskmap.eval.statistics import (
    CONFIDENCE,
    Interval,
    bootstrap_mean_ci,
    improvement_claim,
    paired_difference_ci,
)

Evaluation = EvaluationResult | dict[str, Any]
"""An evaluation as the tables take it: the record, or its JSON (``EvaluationResult.to_json``,
with the ``source`` it was read from)."""


def typed(evaluation: Evaluation) -> EvaluationResult:
    """The ``EvaluationResult`` of an evaluation or its JSON (ValueError naming a bad one)."""
    if isinstance(evaluation, EvaluationResult):
        return evaluation
    return EvaluationResult.from_json(evaluation, source=str(evaluation.get("source", "?")))


def table_one_rows() -> tuple[str, ...]:
    """Table I's rows in order: every registered method's ``rows`` (the zero costmap, the floor,
    first; the occupancy baselines; the learned model kinds in the paper's order; the oracle and
    the supervised ceiling; then any method registered since)."""
    return tuple(row for method in registry.methods() for row in method.rows)


def rows_using_nu() -> tuple[str, ...]:
    """The rows of methods whose costmap changes with nu (kept at the table's nu only)."""
    return tuple(row for method in registry.methods() if method.uses_nu for row in method.rows)


def learned_rows() -> tuple[str, ...]:
    """The rows of trained runs (``Method.needs_run``): the IRL approximators, each compared
    with every baseline."""
    return tuple(row for method in registry.methods() if method.needs_run for row in method.rows)


def paired_references() -> tuple[str, ...]:
    """The rows every learned row is compared with, paired on the test samples (the methods
    registered with ``baseline=True``: the zero costmap and both occupancy baselines)."""
    return tuple(row for method in registry.methods() if method.baseline for row in method.rows)


VI_ALGO = "vi"
"""The ``algo`` of a run trained with the value-iteration baseline."""

NU_TOLERANCE = 1e-9
"""Two risk levels closer than this are the same."""


def table_one(evaluations: Sequence[Evaluation], nu: float = 0.0, seed: int = 0) -> dict[str, Any]:
    """Table I: per method, the mean +- std over seeds of each evaluation's mean MHD [m], its 95%
    bootstrap interval, and (``paired``) each learned row's paired difference to the zero and
    occupancy rows.

    Rows are the registry's (``table_one_rows``). Learned evaluations are grouped by
    ``settings["model"]``; the rows of methods that use nu are kept only at risk level ``nu``,
    the others (which ignore nu) at ``nu`` if any are, else at any nu.
    ValueError if the kept evaluations were made on different test splits. seed: of the
    bootstrap generator.
    """
    rows_in_order = table_one_rows()
    nu_rows, learned = rows_using_nu(), learned_rows()
    groups: dict[str, list[EvaluationResult]] = {row: [] for row in rows_in_order}
    notes: list[str] = []
    for evaluation in map(typed, evaluations):
        key = row_of(evaluation)
        if key not in groups:
            notes.append(f"{_source(evaluation)}: method {key!r} is not a Table I row; skipped")
            continue
        groups[key].append(evaluation)
    for key, members in groups.items():
        at_nu = [e for e in members if same_nu(e, nu)]
        if key in nu_rows or at_nu:
            dropped = len(members) - len(at_nu)
            if dropped and key in nu_rows:
                notes.append(f"{key}: {dropped} evaluation(s) at another nu than {nu:g} left out")
            groups[key] = at_nu
    _check_same_test_split([e for members in groups.values() for e in members])
    ids = _common_sample_ids([e for members in groups.values() for e in members], notes)
    rows = [_table_one_row(key, groups[key], ids, seed, key in learned) for key in rows_in_order]
    paired = [
        _paired_row(key, reference, groups[key], groups[reference], ids, seed)
        for key in learned
        for reference in paired_references()
        if groups[key] and groups[reference]
    ]
    headroom = (
        _paired_row("zero", "oracle", groups["zero"], groups["oracle"], ids, seed)
        if groups["zero"] and groups["oracle"]
        else None
    )
    return {
        "nu": nu,
        "rows": rows,
        "paired": paired,
        "headroom": headroom,
        "level": CONFIDENCE,
        "notes": notes,
    }


def row_label(row: str) -> str:
    """A row's name in Markdown and the report: its method's registry label (a model kind's row
    is its own name)."""
    method = registry.find(row)
    return method.label if method is not None else row


def row_of(evaluation: Evaluation) -> str:
    """Table I row of an evaluation: the model kind for a method with a row per model kind
    (learned: ``Method.table_rows``), else the method."""
    evaluation = typed(evaluation)
    method = evaluation.method
    found = registry.find(method)
    if found is not None and found.table_rows is not None:
        settings = evaluation.settings
        model = str(settings.get("model", "learned"))
        return f"{model} (value iteration)" if settings.get("algo") == VI_ALGO else model
    return method


def _table_one_row(
    method: str, members: list[EvaluationResult], ids: list[str] | None, seed: int, trained: bool
) -> dict[str, Any]:
    means = [e.mean for e in members]
    seeds = [e.settings.get("train_seed") for e in members]
    interval = bootstrap_mean_ci(_mhd_matrix(members, ids), seed=seed) if members else None
    truths = [e.truth for e in members if e.truth]
    return {
        "method": method,
        "label": row_label(method),
        "mean_m": float(np.mean(means)) if means else None,
        "std_m": float(np.std(means, ddof=1)) if len(means) > 1 else None,
        "ci95_m": [interval.low, interval.high] if interval is not None else [None, None],
        "ci_over": ("training seeds and test samples" if len(members) > 1 else "test samples"),
        "seeds": len(means),
        "train_seeds": seeds if trained else [],
        "per_seed_mean_m": means,
        "samples": members[0].n if members else 0,
        "per_sample_std_m": float(np.mean([e.std for e in members])) if means else None,
        "truth": {key: _mean_of(truths, key) for key in ("spearman", "auroc_lethal")}
        if truths
        else None,
        "sources": [_source(e) for e in members],
    }


def _paired_row(
    method: str,
    reference: str,
    members: list[EvaluationResult],
    references: list[EvaluationResult],
    ids: list[str] | None,
    seed: int,
) -> dict[str, Any]:
    interval: Interval = paired_difference_ci(
        _mhd_matrix(members, ids), _mhd_matrix(references, ids), seed=seed
    )
    return {
        "method": method,
        "reference": reference,
        "difference_m": interval.estimate,
        "ci95_m": [interval.low, interval.high],
        "samples": interval.samples,
        "seeds": len(members),
        "claim": improvement_claim(interval),
    }


def _common_sample_ids(evaluations: list[EvaluationResult], notes: list[str]) -> list[str] | None:
    """The sample ids every evaluation holds, sorted (None: an evaluation has no per_sample)."""
    sets = [{str(row["sample_id"]) for row in e.per_sample} for e in evaluations if e.per_sample]
    if not sets or len(sets) < len(evaluations):
        return None
    common = set.intersection(*sets)
    if any(len(s) != len(common) for s in sets):
        notes.append(
            f"the evaluations hold different test samples; intervals and paired differences "
            f"use the {len(common)} they share"
        )
    return sorted(common)


def _mhd_matrix(members: list[EvaluationResult], ids: list[str] | None) -> np.ndarray:
    """[S, N]: each evaluation's per-sample MHD [m] in the order of ids (or its mean only)."""
    if ids is None or not ids:
        return np.array([[e.mean] for e in members])  # [S, 1]: no sample spread
    rows = []
    for evaluation in members:
        by_id = {str(r["sample_id"]): float(r["mhd_m"]) for r in evaluation.per_sample}
        rows.append([by_id[i] for i in ids])
    return np.array(rows)  # [S, N]


def _mean_of(truths: list[dict[str, Any]], key: str) -> float | None:
    values = [float(t[key]) for t in truths if t.get(key) is not None]
    return float(np.mean(values)) if values else None


def same_nu(evaluation: Evaluation, nu: float) -> bool:
    """Whether an evaluation was made at risk level ``nu`` (within ``NU_TOLERANCE``)."""
    return abs(typed(evaluation).nu - nu) <= NU_TOLERANCE


def _check_same_test_split(evaluations: list[EvaluationResult]) -> None:
    by_print: dict[str, list[str]] = {}
    for evaluation in evaluations:
        fingerprint = evaluation.settings.get("data_fingerprint")
        if fingerprint is not None:
            by_print.setdefault(str(fingerprint), []).append(_source(evaluation))
    if len(by_print) > 1:
        detail = "; ".join(f"{fp}: {', '.join(src)}" for fp, src in by_print.items())
        raise ValueError(
            f"the evaluations were made on {len(by_print)} different test splits (by data "
            f"fingerprint): {detail}; a table compares methods on one split"
        )


def _source(evaluation: EvaluationResult) -> str:
    return str(evaluation.source or evaluation.settings.get("run") or "?")


def model_order(model: str) -> tuple[int, str]:
    """A model kind's place in Table I's row order (unknown kinds last, by name)."""
    rows = table_one_rows()
    order = rows.index(model) if model in rows else len(rows)
    return (order, model)


__all__ = [
    "LEARNED_ROWS",
    "NU_TOLERANCE",
    "SUPERVISED_LABEL",
    "VI_ALGO",
    "Evaluation",
    "learned_rows",
    "model_order",
    "paired_references",
    "row_label",
    "row_of",
    "rows_using_nu",
    "same_nu",
    "table_one",
    "table_one_rows",
    "typed",
]
