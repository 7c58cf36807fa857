"""`riskmap costmap`: run a trained ensemble over a log and write GridMaps into a bag.

Maps are built as ``riskmap ingest`` builds them (``IngestConfig``: every ``sample_every_s`` from
the first full map); each becomes one grid_map_msgs/GridMap stamped with its cloud's stamp, in the
odometry frame, with layers ``cost_nu_<nu>`` (CVaR_nu over the ensemble, for each requested nu),
``cost_mean`` and ``cost_std`` (ensemble mean and population std), and on request the 12 feature
layers (heights turned back into the frame's z by adding the vehicle's z). Every layer but
``unknown`` is NaN where the map is unknown (the feature map's ``unknown`` layer): grid_map's
"no data". On request (``occupancy_layer``) one cost layer is also written as a
nav_msgs/OccupancyGrid (``riskmap.export.occupancy``) on ``<topic>/occupancy_grid``.
The output bag (ROS 1 or ROS 2, default the input's kind) also holds the input's odometry, its
/tf_static and /tf, and, where the input's /tf lacks it, the odometry's own transform (odometry
frame -> child frame at every odometry stamp) on /tf, so it replays and shows in RViz on its own.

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
from riskmap.export.occupancy import OCCUPANCY_GRID, occupancy_message, occupancy_values
from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform
from riskmap.ingest.rosbag import (
    ODOMETRY,
    TF,
    TF_STATIC,
    TF_TYPE,
    bag_path,
    ingest_bag,
    open_bag,
    safe_messages,
    stamp_ns,
)
from riskmap.ingest.samples import IngestReport
from riskmap.mapping.features import FEATURE_INDEX, FEATURE_NAMES, HEIGHT_LAYERS, Features

COSTMAP_TOPIC = "/riskmap/costmap"
OCCUPANCY_SUFFIX = "/occupancy_grid"
"""The OccupancyGrid's topic is the GridMap topic followed by this."""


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
    """Layers of one map, float32 [nx, ny] each: costs at each nu, ensemble mean and std,
    features optionally; NaN where the map is unknown (except the ``unknown`` layer itself)."""
    from riskmap.costmaps.cvar import cvar

    x = torch.from_numpy(features.data[None].astype(np.float32))  # [1, C, nx, ny]
    with torch.no_grad():
        members = costmapper.net(costmapper.stats.apply(x))[0]  # [E, nx, ny]
    unknown = features.data[FEATURE_INDEX["unknown"]] > 0.5  # [nx, ny]
    nan = np.float32(np.nan)
    costs = {cost_layer_name(nu): np.asarray(cvar(members, nu), np.float32) for nu in nus}
    costs["cost_mean"] = members.mean(dim=0).numpy().astype(np.float32)
    costs["cost_std"] = members.std(dim=0, unbiased=False).numpy().astype(np.float32)
    layers = {name: np.where(unknown, nan, layer) for name, layer in costs.items()}
    if with_features:
        for name in FEATURE_NAMES:
            layer = features.data[FEATURE_INDEX[name]].astype(np.float32)
            if name in HEIGHT_LAYERS:
                layer = layer + np.float32(z)
            if name != "unknown":
                layer = np.where(unknown, nan, layer)
            layers[name] = layer
    return layers


def cost_layers(nus: list[float]) -> list[str]:
    """The layers of an export that are costs (an OccupancyGrid may show one of them)."""
    return [cost_layer_name(nu) for nu in nus] + ["cost_mean"]


def check_occupancy_layer(layer: str | None, nus: list[float]) -> str | None:
    """The cost layer an OccupancyGrid is made of: ``layer``, or with ``""`` the first nu's;
    None: no OccupancyGrid. ValueError when ``layer`` is not a cost layer of this export."""
    if layer is None:
        return None
    names = cost_layers(nus)
    chosen = layer or names[0]
    if chosen not in names:
        raise ValueError(
            f"--occupancy-grid needs a cost layer of this export, one of {names} (the --nu "
            f"levels and cost_mean); {layer!r} is not one (cost_std and the features are not "
            "costs; add its nu to --nu)"
        )
    return chosen


@dataclass
class ExportReport:
    maps: int = 0
    odometry_copied: int = 0
    tf_copied: int = 0
    """TFMessages copied from the input's /tf and /tf_static."""
    tf_from_odometry: int = 0
    """Odometry transforms written to /tf (0 when the input's /tf holds that edge)."""
    occupancy_grids: int = 0
    occupancy_layer: str = ""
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
    occupancy_layer: str | None = None,
    occupancy_range: tuple[float, float] | None = None,
    device: Any = None,
) -> ExportReport:
    """Write ``out`` (a new bag of ``kind``): GridMaps of the ensemble over ``bag`` + its odometry
    and tf.

    occupancy_layer: None (no OccupancyGrid), a cost layer's name, or ``""`` for the first nu's;
    occupancy_range: the costs (lo, hi) shown as 0 and 100, None: each map's known min and max.
    ValueError, before anything is written, if ``out`` exists (it is never replaced or deleted),
    its folder does not, a nu is outside [-1, 1], or ``occupancy_layer`` is not a cost layer.
    device: the ``torch.device`` the ensemble and its fusion run on (None: the CPU).
    """
    from riskmap.costmaps.costmapper import load_learned
    from riskmap.costmaps.cvar import check_nu

    out = Path(out)
    check_new_output(out, bag)
    for nu in nus:
        check_nu(nu)
    occupancy = check_occupancy_layer(occupancy_layer, nus)
    costmapper = load_learned(checkpoint, device)
    kind = kind or bag_kind(bag)
    report = ExportReport(kind=kind, occupancy_layer=occupancy or "")
    grids = _Occupancy(occupancy, occupancy_range, topic + OCCUPANCY_SUFFIX)
    staging = Path(tempfile.mkdtemp(prefix=".tmp-costmap-", dir=out.parent))
    try:
        staged = staging / out.name
        _write_export(
            costmapper, bag, staged, config, nus, with_features, kind, topic, grids, report
        )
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
    grids: _Occupancy,
    report: ExportReport,
) -> None:
    from riskmap.ingest.bagwriter import LogWriter

    ros1 = kind == "ros1"
    with LogWriter(out, kind) as writer:
        register_gridmap(writer.typestore, ros1)
        edges = _copy_tf(bag, writer, report)
        frame = _copy_odometry(bag, config, writer, report, edges)

        def on_map(stamp: int, features: Features) -> None:
            layers = costmap_layers(costmapper, features, nus, with_features, features.pose[2])
            msg = gridmap_message(
                writer.typestore, ros1, features.grid, layers, stamp, frame, ("cost_mean",)
            )
            writer.write(topic, GRIDMAP, msg, stamp)
            report.maps += 1
            report.layers = list(layers)
            if grids.layer is not None:
                unknown = features.data[FEATURE_INDEX["unknown"]] > 0.5
                values = occupancy_values(layers[grids.layer], unknown, grids.cost_range)
                grid_msg = occupancy_message(
                    writer.typestore, ros1, features.grid, values, stamp, frame
                )
                writer.write(grids.topic, OCCUPANCY_GRID, grid_msg, stamp)
                report.occupancy_grids += 1

        report.ingest = ingest_bag(bag, None, config, on_map=on_map, require_window=False)


@dataclass(frozen=True)
class _Occupancy:
    """What OccupancyGrid an export writes (layer None: none)."""

    layer: str | None
    cost_range: tuple[float, float] | None
    topic: str


def _copy_tf(bag: str | Path, writer: Any, report: ExportReport) -> set[tuple[str, str]]:
    """Copy the input's /tf_static and /tf into ``writer``; return their (parent, child) edges."""
    edges: set[tuple[str, str]] = set()
    scratch = IngestReport()
    with open_bag(bag) as reader:
        for topic in (TF_STATIC, TF):
            info = reader.topics.get(topic)
            if info is None or info.msgtype != TF_TYPE:
                continue
            for _, t, msg in safe_messages(reader, list(info.connections), scratch, topic):
                items = []
                for tf in msg.transforms:
                    tr, r = tf.transform.translation, tf.transform.rotation
                    parent, child = tf.header.frame_id, tf.child_frame_id
                    edges.add((parent.lstrip("/"), child.lstrip("/")))
                    transform = Transform((tr.x, tr.y, tr.z), (r.x, r.y, r.z, r.w))
                    items.append((stamp_ns(tf.header), parent, child, transform))
                writer.tf_stamped(topic, items, t)
                report.tf_copied += 1
    return edges


def _copy_odometry(
    bag: str | Path,
    config: IngestConfig,
    writer: Any,
    report: ExportReport,
    tf_edges: set[tuple[str, str]],
) -> str:
    """Copy the input's odometry topic into ``writer`` and, unless ``tf_edges`` holds it, its
    transform (frame -> child frame) onto /tf; return its frame (the maps' frame)."""
    frame = ""
    scratch = IngestReport()
    with open_bag(bag) as reader:
        info = reader.topics.get(config.odom_topic)
        if info is None or info.msgtype != ODOMETRY:
            from riskmap.ingest.rosbag import connections_of

            connections_of(reader, config.odom_topic, (ODOMETRY,), "--odom", bag)
        for _, t, msg in safe_messages(reader, list(info.connections), scratch, "odometry"):
            p, o, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            stamp = stamp_ns(msg.header)
            parent, child = msg.header.frame_id, msg.child_frame_id
            writer.odometry(
                config.odom_topic, stamp, parent, child, (p.x, p.y, p.z), (o.x, o.y, o.z, o.w),
                tw.linear.x, tw.angular.z, log_ns=t,
            )  # fmt: skip
            if (parent.lstrip("/"), child.lstrip("/")) not in tf_edges:
                pose = Transform((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))
                writer.tf(stamp, [(parent, child, pose)], log_ns=t)
                report.tf_from_odometry += 1
            frame = frame or msg.header.frame_id
            report.odometry_copied += 1
    return frame or "odom"
