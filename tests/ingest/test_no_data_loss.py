"""Nothing an ingest or costmap export did not write is deleted or skipped (issue 19)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from riskmap.cli import main
from riskmap.experiments.simlog import ODOM_TOPIC, POINTS_TOPIC, SimLog, write_sim_bag
from riskmap.ingest.pointcloud import CloudLayout
from riskmap.ingest.rosbag import ingest_bag

from .conftest import ingest_config, new_writer, read_split
from .test_gridmap import tiny_checkpoint

pytest.importorskip("rosbags")  # riskmap's ros extra


def test_two_bags_with_one_name_both_ingest(sim_log: SimLog, reference: dict, tmp_path: Path):
    """a/drive.bag and b/drive.bag (other content): the second's samples are its own, not
    "already there"; a copy of the first elsewhere resumes exactly (all there)."""
    for folder in "abc":
        (tmp_path / folder).mkdir()
    first = write_sim_bag(tmp_path / "a" / "drive.bag", "ros1", sim_log)
    f32 = CloudLayout(xyz_type="f4")  # other bytes, the same stamps
    second = write_sim_bag(tmp_path / "b" / "drive.bag", "ros1", sim_log, layout=f32)
    config = ingest_config(sim_log)
    out = tmp_path / "out"
    one = ingest_bag(first, new_writer(out, config), config)
    two = ingest_bag(second, new_writer(out, config), config)
    assert one.samples_written == two.samples_written == len(reference)
    assert two.samples_skipped_existing == 0
    assert len(read_split(out)) == 2 * len(reference)
    shutil.copy(first, tmp_path / "c" / "drive.bag")
    again = ingest_bag(tmp_path / "c" / "drive.bag", new_writer(out, config), config)
    assert again.samples_written == 0 and again.samples_skipped_existing == len(reference)


def test_a_folder_with_old_style_ids_is_refused(sim_log: SimLog, tmp_path: Path) -> None:
    from riskmap.ingest.samples import source_prefix

    class Writer:
        root = tmp_path

        def existing_ids(self) -> set[str]:
            return {"drive-123456789"}

    with pytest.raises(ValueError, match="older riskmap"):
        source_prefix("drive", "abc", Writer())  # type: ignore[arg-type]
    assert source_prefix("drive2", "abc", Writer()) == "drive2-abc"  # type: ignore[arg-type]


@pytest.fixture
def costmap_inputs(sim_log: SimLog, tmp_path: Path) -> tuple[Path, Path]:
    run = tmp_path / "run"
    run.mkdir()
    tiny_checkpoint(run / "checkpoint.pt")
    (run / "log.jsonl").write_text("{}\n")
    (tmp_path / "logs").mkdir()
    bag = write_sim_bag(tmp_path / "logs" / "in.bag", "ros1", sim_log)
    return run, bag


def costmap(run: Path, bag: Path, out: str, *extra: str) -> int:
    argv = ["costmap", "--run", str(run), "--bag", str(bag), "--out", out]
    return main([*argv, "--points", POINTS_TOPIC, "--odom", ODOM_TOPIC, *extra])


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_costmap_out_never_deletes_what_exists(
    costmap_inputs: tuple[Path, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    run, bag = costmap_inputs
    (tmp_path / "earlier.bag").write_bytes(b"an earlier export")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    (tmp_path / "empty").mkdir()
    before = tree(tmp_path)
    targets = [run, bag.parent, bag, tmp_path / "earlier.bag", tmp_path / "full"]
    for out in [*targets, tmp_path / "empty"]:
        assert costmap(run, bag, str(out)) == 2, out
        assert "never replaces or deletes" in capsys.readouterr().err
    assert costmap(run, bag, str(tmp_path / "full"), "--nu", "5") == 2  # nu checked, folder kept
    assert "--nu" in capsys.readouterr().err
    assert costmap(run, bag, str(tmp_path / "new.bag"), "--nu", "5") == 2
    assert not (tmp_path / "new.bag").exists()
    monkeypatch.chdir(tmp_path)
    assert costmap(run, bag, ".") == 2
    assert costmap(run, bag, str(tmp_path / "missing" / "x.bag")) == 2
    assert "does not exist" in capsys.readouterr().err
    assert tree(tmp_path) == before
    assert (tmp_path / "empty").is_dir()
    assert not any(p.name.startswith(".tmp-") for p in tmp_path.iterdir())
