"""How much a split's expert windows say about cost (``riskmap dataset stats``).

Three measures, each over the expert windows of a split (one window per sample: its T states):

- **chord/path ratio** (``chord_path_ratio``): straight-line distance from the window's first to
  its last position over the length of the path between them; 1 for a straight window, smaller
  the more it bends. Windows that barely bend say little about the map: a planner that knows only
  the goal drives them too.
- **decision** (``holds_decision``): a window holds a decision when the expert's path leaves the
  corridor of half-width ``DECISION_CORRIDOR_M`` around the straight chord from its first to its
  last position somewhere (it did not drive the straight line), *and* the true cost per metre
  along the path differs from that along the chord by at least ``DECISION_COST_MARGIN``:
  ``|c(path) - c(chord)| >= DECISION_COST_MARGIN``, with ``c(p)`` the arc-length mean of the true
  cost of the cells under p (``path_mean_cost``; lethal cells count ``LETHAL_COST``). In words:
  the expert passed cells the straight line avoids, or avoided cells it crosses, and the two
  differ in true cost. A straight window never holds one; a detour around a costly patch does.
- **headroom**: the offline evaluation's MHD (``riskmap.eval.offline.evaluate``: MPPI irl preset,
  lowest-cost sample against the expert) of the all-zero costmap (``ZeroCostmapper``: the goal
  cost only) and of the true cost (``OracleCostmapper``). Their ratio says how much a costmap can
  gain on this split: near 1, no costmap can beat a planner that ignores the terrain.

Intervals are percentile bootstrap 95% intervals over windows
(``riskmap.eval.statistics.bootstrap_ci``); the headroom ratio's interval resamples the windows
paired (the same windows for both methods). Windows of one run overlap (one a second, each 7.5 s
long) and share its world and route, so they are not independent: beside the window intervals,
``headroom`` gives intervals that resample whole **sources** (a sample's ``source``: one expert
run, ``sim:world=W:run=R``; ``riskmap.eval.statistics.cluster_bootstrap_ci``), and says how
many there were. Those are the ones to trust; a split of two or three runs has none worth the
name, whatever its number of windows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from riskmap.eval.statistics import bootstrap_ci, cluster_bootstrap_ci
from riskmap.grid import GridSpec

DECISION_CORRIDOR_M = 2.0
"""Half-width of the corridor around the chord [m] the expert must leave for a decision: about
the vehicle's width, so the tracker's wiggles and a smoothed corner do not count."""
DECISION_COST_MARGIN = 0.25
"""Least difference of the arc-length mean true cost, path against chord, for a decision
[cost per metre]: the difference between dirt and a trail in ``riskmap.sim.truth``'s table."""
PATH_SAMPLE_M = 0.1
"""Spacing of the points at which a path's cost is read [m] (finer than a map cell)."""
CHORD_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
"""Quantiles of the chord/path ratio that ``informativeness`` reports."""


def chord_path_ratio(path: np.ndarray) -> float:
    """Chord over path length of positions path [T, 2+] [m] (extra columns ignored); in [0, 1].

    1.0 for a path shorter than 1 mm (the vehicle stood still: nothing bent).
    """
    xy = _xy(path, "path")
    length = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    if length < 1e-3:
        return 1.0
    return min(float(np.linalg.norm(xy[-1] - xy[0])) / length, 1.0)


def path_mean_cost(path: np.ndarray, cost: np.ndarray, grid: GridSpec) -> float:
    """Arc-length mean [cost per metre] of cost [nx, ny] on ``grid`` under the polyline path
    [N, 2+] [m], read every ``PATH_SAMPLE_M``; points off the grid are left out (NaN if all are).
    """
    xy = _dense(_xy(path, "path"))
    grid.check_array(cost, "cost")
    ij = grid.world_to_cell(xy)
    inside = grid.cell_in_bounds(ij)
    if not inside.any():
        return float("nan")
    ij = ij[inside]
    return float(np.mean(np.asarray(cost, dtype=np.float64)[ij[:, 0], ij[:, 1]]))


def max_offset_from_chord(path: np.ndarray) -> float:
    """Largest distance [m] of the points of path [T, 2+] from the segment first -> last point."""
    xy = _xy(path, "path")
    a, b = xy[0], xy[-1]
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(len(xy)) if denom < 1e-12 else np.clip((xy - a) @ ab / denom, 0.0, 1.0)
    return float(np.linalg.norm(xy - (a + t[:, None] * ab), axis=1).max())


def holds_decision(
    path: np.ndarray,
    cost: np.ndarray,
    grid: GridSpec,
    corridor_m: float = DECISION_CORRIDOR_M,
    margin: float = DECISION_COST_MARGIN,
) -> bool:
    """Whether the expert window path [T, 2+] [m] holds a decision on true cost [nx, ny] (module
    docstring): it leaves the chord's corridor (``corridor_m`` [m]) and its arc-length mean cost
    differs from the chord's by ``margin`` or more."""
    if not (np.isfinite(corridor_m) and corridor_m > 0):
        raise ValueError(f"corridor_m must be a finite length > 0 [m], got {corridor_m}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite cost >= 0, got {margin}")
    xy = _xy(path, "path")
    if max_offset_from_chord(xy) < corridor_m:
        return False
    c_path = path_mean_cost(xy, cost, grid)
    c_chord = path_mean_cost(np.stack([xy[0], xy[-1]]), cost, grid)
    if not (np.isfinite(c_path) and np.isfinite(c_chord)):
        return False
    return abs(c_path - c_chord) >= margin


def window_measures(samples: Any, unknown_index: int | None = None) -> dict[str, np.ndarray]:
    """Per-window chord/path ratio [N], decision flags [N] (NaN where a sample lacks truth),
    ``source`` [N] (str: the run each window comes from; "" where a sample names none) and
    ``unknown_on_path`` [N] (``path_unknown_share``; NaN without ``unknown_index``).

    samples: an iterable of ``DrivingDataset`` items (``expert`` [T, 5], ``grid``, for the
    decision ``truth_cost`` [nx, ny], and raw ``features`` [C, nx, ny] whose channel
    ``unknown_index`` is the unknown layer).
    """
    from riskmap.eval.observable import path_unknown_share

    ratios: list[float] = []
    decisions: list[float] = []
    sources: list[str] = []
    unknown: list[float] = []
    for sample in samples:
        sources.append(str(sample.get("source", "")))
        expert = np.asarray(sample["expert"])
        ratios.append(chord_path_ratio(expert))
        features = sample.get("features")
        if features is None or unknown_index is None:
            unknown.append(float("nan"))
        else:
            layer = np.asarray(features[unknown_index])  # [nx, ny] raw: 1 = no point
            unknown.append(path_unknown_share(expert, layer, sample["grid"]))
        truth = sample.get("truth_cost")
        if truth is None:
            decisions.append(float("nan"))
        else:
            decisions.append(float(holds_decision(expert, np.asarray(truth), sample["grid"])))
    return {
        "chord_path_ratio": np.array(ratios),
        "decision": np.array(decisions),
        "source": np.array(sources, dtype=str),
        "unknown_on_path": np.array(unknown, dtype=np.float64),
    }


def summarize_windows(
    ratios: np.ndarray, decisions: np.ndarray, unknown_on_path: np.ndarray | None = None
) -> dict[str, Any]:
    """JSON-friendly summary of ``window_measures``: quantiles and mean (with 95% CI) of the
    chord/path ratio, the decision share (with 95% CI) over windows with truth, n, and (given
    ``unknown_on_path``) its mean with a 95% CI over the windows that have it."""
    ratios = np.asarray(ratios, dtype=np.float64)
    known = np.asarray(decisions, dtype=np.float64)
    known = known[np.isfinite(known)]
    quantiles = np.quantile(ratios, CHORD_QUANTILES) if len(ratios) else [np.nan] * 5
    out: dict[str, Any] = {
        "n": len(ratios),
        "chord_path_ratio": {
            "quantiles": {
                f"{q:g}": float(v) for q, v in zip(CHORD_QUANTILES, quantiles, strict=True)
            },
            "mean": float(ratios.mean()) if len(ratios) else float("nan"),
            "ci95": list(bootstrap_ci(ratios)),
        },
        "decision": {
            "share": float(known.mean()) if len(known) else float("nan"),
            "ci95": list(bootstrap_ci(known)),
            "n": len(known),
            "corridor_m": DECISION_CORRIDOR_M,
            "cost_margin": DECISION_COST_MARGIN,
        },
    }
    if unknown_on_path is not None:
        share = np.asarray(unknown_on_path, dtype=np.float64)
        share = share[np.isfinite(share)]
        out["unknown_on_path"] = {
            "mean": float(share.mean()) if len(share) else float("nan"),
            "ci95": list(bootstrap_ci(share)),
            "n": len(share),
        }
    return out


def headroom(mhd_zero: np.ndarray, mhd_oracle: np.ndarray, sources: Any = None) -> dict[str, Any]:
    """MHD [m] of the zero costmap and of the oracle over the same windows [N] each, their means
    with 95% CIs, and the ratio mean(zero) / mean(oracle) with a paired bootstrap 95% CI.

    sources: optional [N] labels (the run each window comes from). With them the result also
    holds ``sources`` (how many), ``ratio_ci95_by_source``, the paired difference zero - oracle
    ``difference_m`` (mean and both intervals) and each interval resampled over sources
    (``ci95_by_source``), and ``per_source`` (n and both means per source, in label order).
    """
    zero = np.asarray(mhd_zero, dtype=np.float64)
    oracle = np.asarray(mhd_oracle, dtype=np.float64)
    if zero.shape != oracle.shape or zero.ndim != 1 or len(zero) == 0:
        raise ValueError(
            f"mhd_zero and mhd_oracle must be equal-length non-empty [N] arrays, got "
            f"{zero.shape} and {oracle.shape}"
        )
    pairs = np.stack([zero, oracle], axis=1)  # [N, 2]

    def ratio(rows: np.ndarray) -> float:
        return float(rows[:, 0].mean() / max(rows[:, 1].mean(), 1e-12))

    def difference(rows: np.ndarray) -> float:
        return float(rows[:, 0].mean() - rows[:, 1].mean())

    out: dict[str, Any] = {
        "n": len(zero),
        "zero_mhd_m": {"mean": float(zero.mean()), "ci95": list(bootstrap_ci(zero))},
        "oracle_mhd_m": {"mean": float(oracle.mean()), "ci95": list(bootstrap_ci(oracle))},
        "ratio": ratio(pairs),
        "ratio_ci95": list(bootstrap_ci(pairs, ratio)),
    }
    if sources is None:
        return out
    labels = [str(label) for label in sources]
    if len(labels) != len(zero):
        raise ValueError(f"sources must label each of the {len(zero)} windows, got {len(labels)}")
    out["sources"] = len(set(labels))
    out["zero_mhd_m"]["ci95_by_source"] = list(cluster_bootstrap_ci(zero, labels))
    out["oracle_mhd_m"]["ci95_by_source"] = list(cluster_bootstrap_ci(oracle, labels))
    out["ratio_ci95_by_source"] = list(cluster_bootstrap_ci(pairs, labels, ratio))
    out["difference_m"] = {
        "mean": difference(pairs),
        "ci95": list(bootstrap_ci(pairs, difference)),
        "ci95_by_source": list(cluster_bootstrap_ci(pairs, labels, difference)),
    }
    per_source = []
    for label in sorted(set(labels)):
        rows = pairs[[i for i, other in enumerate(labels) if other == label]]
        per_source.append(
            {
                "source": label,
                "n": len(rows),
                "zero_mhd_m": float(rows[:, 0].mean()),
                "oracle_mhd_m": float(rows[:, 1].mean()),
            }
        )
    out["per_source"] = per_source
    return out


def informativeness(
    root: str | Path, with_headroom: bool = True, seed: int = 0, cost_per_metre: bool = False
) -> dict[str, Any]:
    """The three measures of split folder ``root`` (module docstring), JSON-friendly.

    ``cost_per_metre``: the headroom's solves pay the costmap per metre
    (``MPPIConfig.cost_per_metre``, as ``riskmap evaluate --mppi.cost_per_metre true``), so the
    headroom is the one of a Table I planned so; the headroom's ``cost_per_metre`` says which.

    Keys: ``windows`` (``summarize_windows``) and, if ``with_headroom`` and the split has truth,
    ``headroom`` (``headroom`` of ``riskmap.eval.offline.evaluate`` with ``ZeroCostmapper`` and
    ``OracleCostmapper``, MPPI irl preset, evaluation seed ``seed``, windows grouped by their
    ``source``) and ``headroom_decision_windows`` (the same over the windows that hold a
    decision; None if none does); else ``headroom`` is None.
    """
    from riskmap.costmaps.costmapper import OracleCostmapper, ZeroCostmapper
    from riskmap.data.dataset import DrivingDataset
    from riskmap.data.format import truth_path
    from riskmap.eval.observable import UNKNOWN_COST, ObservableOracleCostmapper
    from riskmap.eval.offline import evaluate
    from riskmap.mppi import MPPIConfig

    probe = DrivingDataset(root, normalize=False)
    has_truth = len(probe) > 0 and all(
        truth_path(probe.root, i).is_file() for i in probe.sample_ids
    )
    dataset = DrivingDataset(root, normalize=False, with_truth=has_truth)
    names = tuple(dataset.manifest.feature_names)
    unknown_index = names.index("unknown") if "unknown" in names else None
    measures = window_measures((dataset[i] for i in range(len(dataset))), unknown_index)
    out: dict[str, Any] = {
        "windows": summarize_windows(
            measures["chord_path_ratio"], measures["decision"], measures["unknown_on_path"]
        ),
        "headroom": None,
    }
    if with_headroom and has_truth:
        solve = MPPIConfig.irl().with_(cost_per_metre=cost_per_metre)
        zero = evaluate(ZeroCostmapper(), dataset, mppi_config=solve, seed=seed)
        oracle = evaluate(OracleCostmapper(), dataset, mppi_config=solve, seed=seed)
        sources = measures["source"]
        mhd_zero = np.array([r["mhd_m"] for r in zero.per_sample])
        mhd_oracle = np.array([r["mhd_m"] for r in oracle.per_sample])
        out["headroom"] = headroom(mhd_zero, mhd_oracle, sources)
        out["headroom"]["ms_per_sample"] = zero.settings["ms_per_sample"]
        out["headroom"]["cost_per_metre"] = cost_per_metre
        if unknown_index is not None:
            seen = evaluate(ObservableOracleCostmapper(), dataset, mppi_config=solve, seed=seed)
            mhd_seen = np.array([r["mhd_m"] for r in seen.per_sample])
            out["observable_headroom"] = headroom(mhd_zero, mhd_seen, sources)
            out["observable_headroom"]["unknown_cost"] = UNKNOWN_COST
        decided = measures["decision"] == 1.0
        out["headroom_decision_windows"] = (
            headroom(mhd_zero[decided], mhd_oracle[decided], sources[decided])
            if decided.any()
            else None
        )
    return out


def _xy(path: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(path, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 2 or arr.shape[0] < 1:
        raise ValueError(f"{name} must have shape [T, 2+] with T >= 1, got {list(arr.shape)}")
    if not np.all(np.isfinite(arr[:, :2])):
        raise ValueError(f"{name} holds non-finite positions")
    return arr[:, :2]


def _dense(xy: np.ndarray) -> np.ndarray:
    """The polyline xy [N, 2] resampled uniformly by arc length every <= PATH_SAMPLE_M."""
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return xy[:1]
    t = np.linspace(0.0, s[-1], max(2, int(np.ceil(s[-1] / PATH_SAMPLE_M)) + 1))
    return np.column_stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])])


def format_informativeness(measures: dict[str, Any]) -> str:
    """``informativeness``'s measures as the lines ``riskmap dataset stats`` prints."""
    w = measures["windows"]
    q = w["chord_path_ratio"]["quantiles"]
    d = w["decision"]
    lo, hi = d["ci95"]
    lines = [
        f"chord/path      {w['n']} windows: 5% {q['0.05']:.3f}, 25% {q['0.25']:.3f}, "
        f"median {q['0.5']:.3f}, 75% {q['0.75']:.3f}, 95% {q['0.95']:.3f} (1 = straight)",
        f"decisions       {d['share']:.1%} of {d['n']} windows with truth [95% CI {lo:.1%}, "
        f"{hi:.1%}] (leave a {d['corridor_m']:g} m corridor around the chord, mean true cost "
        f"differs by >= {d['cost_margin']:g})",
    ]
    u = w.get("unknown_on_path")
    if u is not None and u["n"]:
        lines.append(
            f"unknown on path {u['mean']:.1%} of the windows' length on the map [95% CI "
            f"{u['ci95'][0]:.1%}, {u['ci95'][1]:.1%}] over cells the map holds no point of "
            f"({u['n']} windows)"
        )
    h = measures.get("headroom")
    if h is None:
        lines.append("headroom        not measured (no truth, or --no-headroom)")
    else:
        z, o = h["zero_mhd_m"], h["oracle_mhd_m"]
        lines.append(
            f"headroom        MHD zero {z['mean']:.3f} m [{z['ci95'][0]:.3f}, {z['ci95'][1]:.3f}], "
            f"oracle {o['mean']:.3f} m [{o['ci95'][0]:.3f}, {o['ci95'][1]:.3f}]; zero / oracle "
            f"{h['ratio']:.2f} [{h['ratio_ci95'][0]:.2f}, {h['ratio_ci95'][1]:.2f}] (n = {h['n']}, "
            f"MPPI irl preset{', per metre' if h.get('cost_per_metre') else ''})"
        )
        if "sources" in h:
            lines.append(_by_source_line("by run", h))
        hd = measures.get("headroom_decision_windows")
        if hd is not None and "sources" in hd:
            lines.append(_by_source_line("decisions only", hd))
        ho = measures.get("observable_headroom")
        if ho is not None:
            o = ho["oracle_mhd_m"]
            lines.append(
                f"  observable:     oracle on the cells the map holds, {ho['unknown_cost']:g} on "
                f"unknown ones: MHD {o['mean']:.3f} m [{o['ci95'][0]:.3f}, {o['ci95'][1]:.3f}]; "
                f"zero / it {ho['ratio']:.2f} [{ho['ratio_ci95'][0]:.2f}, "
                f"{ho['ratio_ci95'][1]:.2f}]"
            )
            if "sources" in ho:
                lines.append(_by_source_line("  by run", ho, "observable"))
    return "\n".join(lines)


def _by_source_line(label: str, h: dict[str, Any], ceiling: str = "oracle") -> str:
    """One line of ``format_informativeness``: a headroom's intervals resampled over runs
    (``ceiling`` names the costmap the zero costmap is held against)."""
    r, d = h["ratio_ci95_by_source"], h["difference_m"]
    lo, hi = d["ci95_by_source"]
    return (
        f"  {label + ':':<15} {h['n']} windows of {h['sources']} runs: zero / {ceiling} "
        f"{h['ratio']:.2f} [{r[0]:.2f}, {r[1]:.2f}], zero - {ceiling} {d['mean']:+.3f} m "
        f"[{lo:+.3f}, {hi:+.3f}] (95% CIs resampling runs)"
    )
