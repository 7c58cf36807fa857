"""The method registry: a toy method added by one registration is evaluated by `riskmap
evaluate`, has its row in `riskmap table` and in the report, and plans exactly like the zero
costmap (a constant costmap adds the same cost to every MPPI sample)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from riskmap.cli import main
from riskmap.costmaps import registry
from riskmap.costmaps.costmapper import Costmapper
from riskmap.costmaps.registry import Method, MethodContext
from riskmap.eval.nav_table import group_key, method_label, method_order
from riskmap.eval.tables import table_one_rows

from .conftest import TinyWorld

FAST = ["--samples", "256", "--iterations", "3"]
TOY = "constant_half"
TOY_LABEL = "constant half (toy)"


class ConstantCostmapper(Costmapper):
    """Every cell costs 0.5, whatever the features and nu."""

    name = TOY
    method = TOY

    def costmap(self, features: torch.Tensor, nu: float = 0.0) -> torch.Tensor:
        batch, _, nx, ny = features.shape  # [B, C, nx, ny]
        return torch.full((batch, nx, ny), 0.5)


def _build(context: MethodContext) -> tuple[Costmapper, dict[str, float]]:
    return ConstantCostmapper(), {"constant": 0.5}


@pytest.fixture
def toy() -> Iterator[Method]:
    method = registry.register(
        Method(name=TOY, label=TOY_LABEL, short_label="half", colour="#123456", build=_build)
    )
    yield method
    registry.unregister(TOY)


def test_a_registered_method_is_evaluated_tabled_and_reported(
    tiny: TinyWorld, toy: Method, tmp_path: Path
) -> None:
    from riskmap.report.html import _row_method, _short_label, write_report

    root, test = tmp_path / "demo", str(tiny.test)
    evals = root / "baselines"
    for method in (TOY, "zero"):
        argv = ["evaluate", "--method", method, "--data", test, "--out", str(evals), *FAST]
        assert main(argv) == 0
    mine = json.loads((evals / f"eval_{TOY}_nu0.json").read_text())
    zero = json.loads((evals / "eval_zero_nu0.json").read_text())
    assert mine["method"] == TOY and mine["settings"]["constant"] == 0.5
    # A constant costmap shifts every sample's cost by the same amount: the plans are the zero
    # costmap's, sample by sample (same seeds), up to float32 rounding of the weights [m].
    expected = [r["mhd_m"] for r in zero["per_sample"]]
    assert [r["mhd_m"] for r in mine["per_sample"]] == pytest.approx(expected, abs=1e-6)

    assert main(["table", "--runs", str(evals), "--out", str(root / "tables")]) == 0
    table = json.loads((root / "tables" / "table.json").read_text())
    rows = {row["method"]: row for row in table["table_1"]["rows"]}
    assert list(rows)[-1] == TOY  # registered last: the last row
    assert rows[TOY]["label"] == TOY_LABEL and rows[TOY]["mean_m"] == pytest.approx(mine["mean"])
    assert rows[TOY]["samples"] == mine["n"]
    assert (
        f"| {TOY_LABEL} | {mine['mean']:.3f} +- n/a |" in (root / "tables" / "table.md").read_text()
    )

    page = write_report(root).read_text()
    assert TOY_LABEL in page
    assert _short_label(TOY) == "half" and _row_method(TOY).colour == "#123456"


def test_a_registered_method_is_a_choice_of_the_commands_until_unregistered(
    toy: Method, capsys: pytest.CaptureFixture[str]
) -> None:
    assert TOY in registry.names() and TOY in registry.names(navigates=True)
    assert table_one_rows()[-1] == TOY
    with pytest.raises(SystemExit):
        main(["navigate", "--help"])
    assert TOY in capsys.readouterr().out
    registry.unregister(TOY)
    try:
        assert TOY not in table_one_rows()
        with pytest.raises(SystemExit):
            main(["evaluate", "--method", TOY, "--data", "x", "--out", "y"])
        assert "invalid choice" in capsys.readouterr().err
    finally:
        registry.register(toy)  # the fixture unregisters it


def test_table_three_reads_nu_and_labels_from_the_registry(toy: Method) -> None:
    drive = {"method": TOY, "nu": 0.9}
    assert group_key(drive) == (TOY, None)  # uses_nu is False: grouped over nu
    assert method_label(drive) == TOY_LABEL
    assert method_order(drive)[0] == registry.names().index(TOY)
    assert group_key({"method": "learned", "nu": 0.9}) == ("learned", 0.9)
    assert group_key({"method": "occupancy_fixed", "nu": 0.9}) == ("occupancy_fixed", None)
    assert method_label({"method": "learned", "nu": -0.9}) == "IRL (CVaR -0.9)"
    assert method_label({"method": "oracle", "nu": 0.0}) == "Oracle (true cost)"


def test_the_registry_refuses_what_it_cannot_hold(toy: Method) -> None:
    with pytest.raises(ValueError, match="registered already"):
        registry.register(toy)
    assert registry.register(toy, replace=True) is toy
    with pytest.raises(ValueError, match="built in"):
        registry.unregister("oracle")
    with pytest.raises(ValueError, match="unknown method 'nope'; registered: zero, occupancy"):
        registry.get("nope")
    with pytest.raises(ValueError, match="lowercase"):
        Method(name="Bad Name", label="bad", build=_build)


def test_the_built_in_methods_and_what_they_read() -> None:
    assert registry.names()[: len(registry.BUILT_IN)] == registry.BUILT_IN
    flags = {
        m.name: (m.uses_nu, m.needs_truth, m.needs_train, m.needs_run, m.navigates)
        for m in registry.methods()
        if m.name in registry.BUILT_IN
    }
    assert flags == {
        "zero": (False, False, False, False, True),
        "occupancy": (False, False, True, False, True),
        "occupancy_fixed": (False, False, False, False, True),
        "learned": (True, False, False, True, True),
        "oracle": (False, True, False, False, True),
        "supervised": (False, False, True, False, False),
    }
    context = MethodContext(feature_names=(), features_from="nowhere")
    fixed, provenance = registry.get("occupancy_fixed").build(context)
    assert fixed.method == "occupancy_fixed" and provenance["height_threshold_m"] == 0.5
    oracle, _ = registry.get("oracle").build(context)
    assert oracle.needs_truth and oracle.method == "oracle"
    with pytest.raises(ValueError, match="occupancy threshold is fit on a training split"):
        registry.get("occupancy").build(context)
    with pytest.raises(ValueError, match="needs --run RUN"):
        registry.get("learned").build(context)


def test_the_route_legend_names_a_registered_method_by_its_label(toy: Method) -> None:
    from riskmap.report.navigation import result_label

    assert result_label({"method": TOY, "nu": 0.0}) == TOY_LABEL
    assert result_label({"method": "occupancy_fixed", "nu": 0.0}) == "occupancy (0.5 m)"
    learned = {"method": "learned", "nu": 0.9, "settings": {"model": "linear"}}
    assert result_label(learned) == "IRL Linear CVaR 0.9"  # model kind by its paper name
