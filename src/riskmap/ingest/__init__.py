"""Real driving logs in: ROS 1 / ROS 2 bags (rosbags), KITTI-style folders, LAS/LAZ files.

Bottom-up: ``pointcloud`` (PointCloud2 decoding, no ROS), ``frames`` (transforms),
``trajectory`` (odometry interpolation), ``samples`` (clouds + trajectory -> dataset samples, the
simulator's choices), then the adapters ``rosbag``, ``kitti`` and ``mapfile``; ``bagwriter`` writes
bags (``riskmap.experiments.simlog`` uses it for simulated logs). Modules that need rosbags or
laspy import them lazily.
"""

from riskmap.ingest.config import IngestConfig
from riskmap.ingest.frames import Transform
from riskmap.ingest.pointcloud import CloudLayout, DecodedCloud, decode_pointcloud2
from riskmap.ingest.samples import IngestReport, TimedCloud, ingest_clouds
from riskmap.ingest.trajectory import Trajectory

__all__ = [
    "CloudLayout",
    "DecodedCloud",
    "IngestConfig",
    "IngestReport",
    "TimedCloud",
    "Trajectory",
    "Transform",
    "decode_pointcloud2",
    "ingest_clouds",
]
