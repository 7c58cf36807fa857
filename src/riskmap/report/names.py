"""The one table of readable names the report shows for methods, model kinds and runs.

Methods take their label from the method registry (``riskmap.costmaps.registry``); a learned
row is a model kind (``linear``, ``resnet_sigmoid``, ...), named as in the paper's Table I
(``MODEL_LABELS``); a run folder (``resnet_sigmoid_vi-seed1``) is its model, its algorithm and its
seed. ``plural(n, word)`` writes ``1 intervention`` / ``2 interventions``.
"""

from __future__ import annotations

MODEL_LABELS: dict[str, str] = {
    "linear": "Linear",
    "linear_sigmoid": "Linear Sigmoid",
    "resnet": "ResNet",
    "resnet_sigmoid": "ResNet Sigmoid",
}
"""The paper's Table I name of each model kind (``riskmap.costmaps.networks.KINDS``)."""
CODE_NAME_LABELS: dict[str, str] = {
    "occupancy": "occupancy",
    "occupancy_fixed": "occupancy (0.5 m)",
    "zero": "zero costmap",
    "oracle": "oracle",
}
"""Short names of the methods that ignore nu (route legends), and the name shown for a method
whose registry label is its code name (``occupancy_fixed``)."""
ALGO_SUFFIXES: dict[str, str] = {"_vi": "value iteration"}
"""Run-name suffixes (before ``-seed``) and the training algorithm they name (none: MaxEnt MPPI)."""
SEED_MARK = "-seed"
"""A run of seed s > 0 is named ``<model>-seed<s>`` (``riskmap.experiments.pipeline.run_name``)."""


def model_label(kind: str) -> str:
    """A model kind's readable name (``resnet_sigmoid`` -> ``ResNet Sigmoid``); an unknown kind
    with its underscores as spaces."""
    return MODEL_LABELS.get(kind, kind.replace("_", " "))


def row_label(row: str) -> str:
    """A Table I row's name: its method's registry label, or ``IRL <model>`` for a model kind."""
    import riskmap.costmaps.registry as registry

    method = registry.find(row)
    if method is None:
        return f"IRL {model_label(row)}"
    if method.label == method.name:
        return CODE_NAME_LABELS.get(row, row.replace("_", " "))
    return method.label


def run_label(run: str) -> str:
    """A run folder's readable name: ``resnet_sigmoid_vi-seed1`` -> ``ResNet Sigmoid (value
    iteration, seed 1)``, ``linear`` -> ``Linear``."""
    name, _, seed = run.partition(SEED_MARK)
    notes = []
    for suffix, algo in ALGO_SUFFIXES.items():
        if name.endswith(suffix) and name[: -len(suffix)] in MODEL_LABELS:
            name = name[: -len(suffix)]
            notes.append(algo)
    if seed:
        notes.append(f"seed {seed}")
    label = model_label(name)
    return f"{label} ({', '.join(notes)})" if notes else label


def plural(count: int, word: str, many: str | None = None) -> str:
    """``1 intervention``, ``0 interventions``, ``2 interventions`` (``many``: an irregular
    plural, default ``word + "s"``)."""
    return f"{count} {word if count == 1 else (many or word + 's')}"
