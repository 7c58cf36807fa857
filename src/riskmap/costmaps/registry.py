"""The method registry: every costmap method riskmap evaluates, drives and tabulates, once.

A ``Method`` is one frozen record: its name (the ``--method`` value, a result's ``method``, the
``eval_<name>_nu<nu>.json`` file name), its labels for tables and figures, what it reads (nu, the
test split's truth, a training split, a trained run) and how its costmapper is built from a
``MethodContext``. The commands (``riskmap evaluate``, ``table``, ``navigate``), Tables I and III,
the report's figures and the findings read this registry; none names a method by a string of its
own. Adding a method is one ``register(Method(...))`` call (``unregister`` takes it out again,
for tests)::

    from riskmap.costmaps.registry import Method, register

    register(Method(name="half", label="half (constant 0.5)", build=lambda c: (Half(), {})))

The built-in methods, in the order tables show them: ``zero`` (the floor), ``occupancy`` (the
height threshold fit on a training split), ``occupancy_fixed`` (the authors' 0.5 m), ``learned``
(a trained run's ensemble at CVaR_nu; Table I shows one row per model kind), ``oracle`` (the
true cost, given to the costmapper per scene: ``Costmapper.with_truth``) and ``supervised``
(a per-cell regressor fit on a training split's truth: a ceiling, offline only).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from riskmap.costmaps.costmapper import (
    Costmapper,
    OccupancyCostmapper,
    OracleCostmapper,
    ZeroCostmapper,
    load_run,
)
from riskmap.costmaps.networks import KINDS
from riskmap.costmaps.occupancy import OccupancyConfig, fit_occupancy_config

if TYPE_CHECKING:
    from riskmap.data.dataset import DrivingDataset

Built = tuple[Costmapper, dict[str, Any]]
"""A built method: its costmapper and its provenance (merged into a result's ``settings``)."""


def _no_training_split(purpose: str, with_truth: bool) -> DrivingDataset:
    raise ValueError(f"the {purpose} is fit on a training split, and none was given")


@dataclass(frozen=True)
class MethodContext:
    """What a command offers a method's ``build``: each method takes what it needs."""

    feature_names: tuple[str, ...]
    """The feature layers the costmapper will be fed (checked against a run's)."""
    features_from: str
    """Where those features come from, for errors (``test folder X``, ``the navigation mapper``)."""
    run: Path | None = None
    """A run folder from ``riskmap train`` (``needs_run`` methods)."""
    open_train: Callable[[str, bool], DrivingDataset] = _no_training_split
    """``open_train(purpose, with_truth)``: the training split with raw features (``needs_train``
    methods); the command resolves and checks it and words its errors (ValueError)."""
    device: Any = None
    """The ``torch.device`` a learned costmapper runs on (None: the CPU)."""


@dataclass(frozen=True)
class Method:
    """One costmap method."""

    name: str
    """The ``--method`` value, a result's ``method``, its file names; ``[a-z0-9_]``."""
    label: str
    """Its name in Table I and the report (``zero (floor: goal cost only)``)."""
    build: Callable[[MethodContext], Built]
    """Its costmapper (whose ``method`` is ``name``) and provenance from a context."""
    short_label: str | None = None
    """Its bar label in the report's Table I figure (default ``label``)."""
    nav_label: str | None = None
    """Its name in Table III (default ``label``; a ``uses_nu`` method is ``IRL (CVaR nu)``)."""
    colour: str = "#7f7f7f"
    """Its colour in the report's figures (hex RGB)."""
    uses_nu: bool = False
    """Whether its costmap changes with the CVaR risk level nu (else results are grouped over
    nu and the tables keep it at any nu)."""
    needs_truth: bool = False
    """Whether it reads the test scene's true cost (only simulated splits carry it)."""
    needs_train: bool = False
    """Whether it is fit on a training split (``MethodContext.open_train``)."""
    needs_run: bool = False
    """Whether it is a trained run (``MethodContext.run``; ``riskmap evaluate`` writes into it)."""
    navigates: bool = True
    """Whether ``riskmap navigate`` offers it (a closed-loop drive)."""
    baseline: bool = False
    """Whether every other row is compared with it, paired (Tables I and III)."""
    table_rows: tuple[str, ...] | None = None
    """Its Table I rows (default ``(name,)``; learned: one per model kind)."""

    def __post_init__(self) -> None:
        if not self.name or not all(c.islower() or c.isdigit() or c == "_" for c in self.name):
            raise ValueError(f"Method name must be lowercase [a-z0-9_], got {self.name!r}")
        if not self.label:
            raise ValueError(f"Method {self.name!r} needs a label")

    @property
    def rows(self) -> tuple[str, ...]:
        """Its Table I rows."""
        return self.table_rows if self.table_rows is not None else (self.name,)


_REGISTRY: dict[str, Method] = {}


def register(method: Method, replace: bool = False) -> Method:
    """Add ``method`` (last in table order); ValueError if its name is taken (unless
    ``replace``). Returns it."""
    if method.name in _REGISTRY and not replace:
        raise ValueError(f"method {method.name!r} is registered already (pass replace=True)")
    _REGISTRY[method.name] = method
    return method


def unregister(name: str) -> Method:
    """Remove a registered method (tests that registered a toy one); returns it."""
    if name in BUILT_IN:
        raise ValueError(f"method {name!r} is built in and cannot be unregistered")
    if name not in _REGISTRY:
        raise ValueError(f"no method {name!r} is registered; registered: {names()}")
    return _REGISTRY.pop(name)


def get(name: str) -> Method:
    """The method called ``name``; ValueError naming the registered ones."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown method {name!r}; registered: {', '.join(names())}")
    return _REGISTRY[name]


def find(name: str) -> Method | None:
    """The method called ``name``, or None (a result of a method no longer registered)."""
    return _REGISTRY.get(name)


def methods() -> tuple[Method, ...]:
    """Every registered method, in table order."""
    return tuple(_REGISTRY.values())


def names(navigates: bool | None = None) -> tuple[str, ...]:
    """The registered names in table order (only those ``riskmap navigate`` offers, with
    ``navigates=True``): the commands' ``--method`` choices."""
    return tuple(m.name for m in _REGISTRY.values() if navigates is None or m.navigates)


def uses_nu(name: str) -> bool:
    """Whether method ``name``'s costmap changes with nu (an unknown method: assumed so)."""
    method = find(name)
    return method.uses_nu if method is not None else True


def label(name: str) -> str:
    """Method ``name``'s table label (the name itself if none is registered)."""
    method = find(name)
    return method.label if method is not None else name


# The built-in methods.


def _zero(context: MethodContext) -> Built:
    return ZeroCostmapper(), {}


def _oracle(context: MethodContext) -> Built:
    return OracleCostmapper(), {}


def _occupancy_provenance(config: OccupancyConfig, source: str) -> dict[str, Any]:
    return {
        "occupancy": asdict(config),
        "height_threshold_m": config.height_threshold_m,
        "threshold_fit_on": source,
    }


def _occupancy(context: MethodContext) -> Built:
    train = context.open_train("occupancy threshold", False)
    config = fit_occupancy_config(train)
    return OccupancyCostmapper(config), _occupancy_provenance(config, str(train.root))


def _occupancy_fixed(context: MethodContext) -> Built:
    config = OccupancyConfig()
    return OccupancyCostmapper(config, method="occupancy_fixed"), _occupancy_provenance(
        config, "fixed (the authors' lethal height)"
    )


def _learned(context: MethodContext) -> Built:
    if context.run is None:
        raise ValueError("--method learned needs --run RUN (a folder from riskmap train)")
    return load_run(context.run, context.feature_names, context.features_from, context.device)


def _supervised(context: MethodContext) -> Built:
    from riskmap.costmaps.supervised import fit_supervised
    from riskmap.data.normalization import NormalizationStats

    train = context.open_train("supervised ceiling", True)
    if train.manifest.split != "train":
        raise ValueError(
            f"the supervised ceiling is fit on a training split; {train.root} is a "
            f"{train.manifest.split!r} split"
        )
    pairs = []
    for i in range(len(train)):
        sample = train[i]
        pairs.append((sample["features"], sample["truth_cost"]))
    costmapper = fit_supervised(pairs, NormalizationStats.load(train.root))
    weights = costmapper.weights
    return costmapper, {
        "label": SUPERVISED_LABEL,
        "supervised": asdict(costmapper.config),
        "supervised_weights": [float(w) for w in weights] if weights is not None else None,
        "fit_on": str(train.root),
        "fit_samples": len(pairs),
    }


SUPERVISED_LABEL = "supervised (ceiling, sees the truth)"
"""How the supervised row (``riskmap.costmaps.supervised``) is named everywhere: fit on the
training split's true cost, which IRL never sees, it is a ceiling, never a competitor."""

LEARNED_ROWS: tuple[str, ...] = tuple(KINDS)
"""Table I's rows of the learned method: one per model kind (``riskmap.costmaps.KINDS``)."""

BUILT_IN: tuple[str, ...] = (
    "zero",
    "occupancy",
    "occupancy_fixed",
    "learned",
    "oracle",
    "supervised",
)
"""The methods riskmap ships, in table order."""

for _method in (
    Method(
        name="zero",
        label="zero (floor: goal cost only)",
        short_label="zero (floor)",
        nav_label="Zero costmap (goal only)",
        colour="#555555",
        baseline=True,
        build=_zero,
    ),
    Method(
        name="occupancy",
        label="occupancy",
        nav_label="Baseline (occupancy, fitted)",
        colour="#999999",
        needs_train=True,
        baseline=True,
        build=_occupancy,
    ),
    Method(
        name="occupancy_fixed",
        label="occupancy_fixed",
        nav_label="Baseline (occupancy, 0.5 m)",
        colour="#bbbbbb",
        baseline=True,
        build=_occupancy_fixed,
    ),
    Method(
        name="learned",
        label="learned",
        colour="#e76f51",
        uses_nu=True,
        needs_run=True,
        table_rows=LEARNED_ROWS,
        build=_learned,
    ),
    Method(
        name="oracle",
        label="oracle (true cost)",
        nav_label="Oracle (true cost)",
        colour="#2a9d8f",
        needs_truth=True,
        build=_oracle,
    ),
    Method(
        name="supervised",
        label=SUPERVISED_LABEL,
        short_label="supervised (ceiling,\nsees the truth)",
        colour="#8ab17d",
        needs_train=True,
        navigates=False,
        build=_supervised,
    ),
):
    register(_method)


__all__ = [
    "BUILT_IN",
    "LEARNED_ROWS",
    "SUPERVISED_LABEL",
    "Built",
    "Method",
    "MethodContext",
    "find",
    "get",
    "label",
    "methods",
    "names",
    "register",
    "unregister",
    "uses_nu",
]
