"""`riskmap costmap`: run a trained ensemble over a log and write GridMaps into a bag.

Maps are built as ``riskmap ingest`` builds them (``IngestConfig``: every ``sample_every_s`` from
the first full map); each becomes one grid_map_msgs/GridMap stamped with its cloud's stamp, in the
odometry frame, with layers ``cost_nu_<nu>`` (CVaR_nu over the ensemble, for each requested nu),
``cost_mean`` and ``cost_std`` (ensemble mean and population std), and on request the 12 feature
layers (heights turned back into the frame's z by adding the vehicle's z, NaN where unknown).
The output bag (ROS 1 or ROS 2, default the input's kind) also holds the input's odometry, so it
replays and shows in RViz on its own.

The output path must not exist: every argument is checked first, the bag is written under a
fresh temporary name in the output's folder and moved into place only when it is whole. An
existing file or folder (an earlier bag, a run folder, the input's folder, ``.``) is refused,
never replaced or deleted; a failed export removes only its own temporary folder.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from riskmap.export.gridmap import GRIDMAP, gridmap_message, register_gridmap
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.rosbag import ODOMETRY, bag_path, ingest_bag, open_bag, safe_messages
from riskmap.ingest.samples import IngestReport
from riskmap.mapping.features import FEATURE_INDEX, FEATURE_NAMES, HEIGHT_LAYERS, Features

COSTMAP_TOPIC = "/riskmap/costmap"


def cost_layer_name(nu: float) -> str:
    """Layer name of CVaR_nu, e.g. ``cost_nu_0.9``, ``cost_nu_-0.5``."""
    return f"cost_nu_{nu:g}"


def bag_kind(path: str | Path) -> str:
    """``"ros1"`` for a .bag file, else the ROS 2 storage (``"sqlite3"`` or ``"mcap"``)."""
    p = bag_path(path)
    if p.is_file():
        return "ros1"
    return "mcap" if any(p.glob("*.mcap")) else "sqlite3"


def costmap_layers(
    costmapper: Any, features: Features, nus: list[float], with_features: bool, z: float
) -> dict[str, np.ndarray]:
    """Layers of one map: costs at each nu, ensemble mean and std, features optionally."""
    from riskmap.costmaps.cvar import cvar

    x = torch.from_numpy(features.data[None].astype(np.float32))  # [1, C, nx, ny]
    with torch.no_grad():
        members = costmapper.net(costmapper.stats.apply(x))[0]  # [E, nx, ny]
    layers = {cost_layer_name(nu): np.asarray(cvar(members, nu), np.float32) for nu in nus}
    layers["cost_mean"] = members.mean(dim=0).numpy().astype(np.float32)
    layers["cost_std"] = members.std(dim=0, unbiased=False).numpy().astype(np.float32)
    if with_features:
        unknown = features.data[FEATURE_INDEX["unknown"]] > 0.5
        for name in FEATURE_NAMES:
            layer = features.data[FEATURE_INDEX[name]].astype(np.float32)
            if name in HEIGHT_LAYERS:
                layer = layer + np.float32(z)
            if name != "unknown":
                layer = np.where(unknown, np.float32(np.nan), layer)
            layers[name] = layer
    return layers


@dataclass
class ExportReport:
    maps: int = 0
    odometry_copied: int = 0
    layers: list[str] = field(default_factory=list)
    kind: str = ""
    ingest: IngestReport | None = None


def export_costmaps(
    checkpoint: str | Path,
    bag: str | Path,
    out: str | Path,
    config: IngestConfig,
    nus: list[float],
    *,
    with_features: bool = False,
    kind: str | None = None,
    topic: str = COSTMAP_TOPIC,
) -> ExportReport:
    """Write ``out`` (a new bag of ``kind``): GridMaps of the ensemble over ``bag`` + its odometry.

    ValueError, before anything is written, if ``out`` exists (it is never replaced or deleted),
    its folder does not, or a nu is outside [-1, 1].
    """
    from riskmap.costmaps.costmapper import load_learned
    from riskmap.costmaps.cvar import check_nu

    out = Path(out)
    check_new_output(out, bag)
    for nu in nus:
        check_nu(nu)
    costmapper = load_learned(checkpoint)
    kind = kind or bag_kind(bag)
    report = ExportReport(kind=kind)
    staging = Path(tempfile.mkdtemp(prefix=".tmp-costmap-", dir=out.parent))
    try:
        staged = staging / out.name
        _write_export(costmapper, bag, staged, config, nus, with_features, kind, topic, report)
        check_new_output(out, bag)  # nothing appeared there meanwhile
        os.rename(staged, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # only the folder made above
    return report


def check_new_output(out: Path, bag: str | Path) -> None:
    """ValueError unless ``out`` is a new path in an existing folder (and not the input bag)."""
    if out.exists() or out.is_symlink():
        what = "is the input bag" if out.resolve() == bag_path(bag).resolve() else "exists"
        raise ValueError(
            f"--out {str(out)!r} {what}: riskmap costmap writes a new bag and never replaces or "
            f"deletes an existing file or folder; give a path that does not exist yet"
        )
    if not out.parent.is_dir():
        raise ValueError(f"--out {str(out)!r}: folder {str(out.parent)!r} does not exist")


def _write_export(
    costmapper: Any,
    bag: str | Path,
    out: Path,
    config: IngestConfig,
    nus: list[float],
    with_features: bool,
    kind: str,
    topic: str,
    report: ExportReport,
) -> None:
    from riskmap.ingest.bagwriter import LogWriter

    with LogWriter(out, kind) as writer:
        register_gridmap(writer.typestore, kind == "ros1")
        frame = _copy_odometry(bag, config, writer, report)

        def on_map(stamp: int, features: Features) -> None:
            layers = costmap_layers(costmapper, features, nus, with_features, features.pose[2])
            msg = gridmap_message(
                writer.typestore, kind == "ros1", features.grid, layers, stamp, frame,
                ("cost_mean",),
            )  # fmt: skip
            writer.write(topic, GRIDMAP, msg, stamp)
            report.maps += 1
            report.layers = list(layers)

        report.ingest = ingest_bag(bag, None, config, on_map=on_map, require_window=False)


def _copy_odometry(bag: str | Path, config: IngestConfig, writer: Any, report: ExportReport) -> str:
    """Copy the input's odometry topic into ``writer``; return its frame (the maps' frame)."""
    frame = ""
    scratch = IngestReport()
    with open_bag(bag) as reader:
        info = reader.topics.get(config.odom_topic)
        if info is None or info.msgtype != ODOMETRY:
            from riskmap.ingest.rosbag import connections_of

            connections_of(reader, config.odom_topic, (ODOMETRY,), "--odom", bag)
        for _, t, msg in safe_messages(reader, list(info.connections), scratch, "odometry"):
            p, o, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            writer.odometry(
                config.odom_topic, stamp, msg.header.frame_id, msg.child_frame_id,
                (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), tw.linear.x, tw.angular.z, log_ns=t,
            )  # fmt: skip
            frame = frame or msg.header.frame_id
            report.odometry_copied += 1
    return frame or "odom"
