"""IngestConfig: what `riskmap ingest` reads from a log and how it turns it into samples."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from riskmap.ingest.frames import Transform
from riskmap.mapping.features import MapConfig

PRESETS = ("default", "tartandrive2", "rellis3d")


@dataclass(frozen=True)
class IngestConfig:
    """Topics, frames and the sampling of a log (the simulator's choices by default)."""

    points_topic: str = ""
    """sensor_msgs/PointCloud2 topic of the lidar."""
    odom_topic: str = ""
    """nav_msgs/Odometry topic of the vehicle's pose and twist (its child frame = the base)."""
    steer_topic: str = ""
    """Optional std_msgs/Float32 or Float64 topic of the front-wheel angle [rad]; empty: steer
    from the yaw rate (kinematic bicycle with ``wheelbase_m``)."""
    sensor_to_base: Transform | None = None
    """Cloud frame -> odometry child frame; None: look it up in the log's /tf_static and /tf
    (moving edges at each cloud's stamp; identity when the cloud is already in the base or
    odometry frame)."""
    map: MapConfig = field(default_factory=MapConfig.paper)
    """The feature map of each sample."""
    n_scans: int = 10
    """Scans the mapper buffers."""
    scan_skip: int = 2
    """The paper's point-cloud skip k_p (every skip-th buffered scan, newest first)."""
    sample_every_s: float = 1.0
    """One sample per this much log time [s]."""
    dt_s: float = 0.1
    """Time between expert states [s]."""
    horizon_steps: int = 75
    """T, expert states per sample."""
    max_gap_s: float = 0.5
    """Odometry gaps longer than this split the log; no pose is interpolated across one, nor a
    moving /tf transform across a gap this long between its samples [s]."""
    wheelbase_m: float = 3.0
    """L [m] for steer from yaw rate."""
    min_speed: float = 0.5
    """|v| floor [m/s] of the steer-from-yaw-rate formula."""
    split: str = "train"
    """Dataset split written."""

    def __post_init__(self) -> None:
        for name in ("n_scans", "scan_skip", "horizon_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        for name in ("sample_every_s", "dt_s", "max_gap_s", "wheelbase_m", "min_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {self.split!r}")

    @property
    def dt_ns(self) -> int:
        return round(self.dt_s * 1e9)

    @property
    def used_scans(self) -> int:
        """Scans in each map: ceil(n_scans / scan_skip)."""
        return -(-self.n_scans // self.scan_skip)

    def with_(self, **changes: Any) -> IngestConfig:
        return replace(self, **changes)

    @classmethod
    def default(cls) -> IngestConfig:
        return cls()

    @classmethod
    def tartandrive2(cls) -> IngestConfig:
        """TartanDrive 2.0 (ROS 1 bags): the first Velodyne and the filtered odometry."""
        return cls(points_topic="/velodyne_1/velodyne_points", odom_topic="/odometry/filtered_odom")

    @classmethod
    def rellis3d(cls) -> IngestConfig:
        """RELLIS-3D (ROS 1 bags): the Ouster OS1-64 and the filtered odometry."""
        return cls(points_topic="/os1_cloud_node/points", odom_topic="/odometry/filtered")

    @classmethod
    def from_preset(cls, name: str) -> IngestConfig:
        if name not in PRESETS:
            raise ValueError(f"unknown ingest preset {name!r}; valid: {', '.join(PRESETS)}")
        preset: Callable[[], IngestConfig] = getattr(cls, name)
        return preset()

    @classmethod
    def from_simulation(cls, sim: Any, **topics: Any) -> IngestConfig:
        """The sampling of a ``SimulationConfig`` (map, scans, skip, horizon, dt, wheelbase)."""
        return cls(
            map=sim.map,
            n_scans=sim.n_scans,
            scan_skip=sim.scan_skip,
            sample_every_s=sim.sample_every_s,
            dt_s=sim.expert.dt,
            horizon_steps=sim.horizon_steps,
            wheelbase_m=sim.expert.model.wheelbase,
            **topics,
        )

    def settings(self) -> dict[str, Any]:
        """The manifest's settings (plain JSON; compared on resume; topics excluded so bags with
        other topic names may join a split)."""
        d = asdict(self)
        for key in ("points_topic", "odom_topic", "steer_topic", "sensor_to_base", "split"):
            d.pop(key)
        return {"ingest": _jsonable(d)}


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value
