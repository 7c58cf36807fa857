"""Logs made from the simulator: an expert drive, its 10 Hz scans, written as a bag or KITTI folder.

The ground truth of the ingestion tests and the benchmark: ``simulate_log`` drives the expert
through a world exactly as ``riskmap simulate`` does (same world, start, goal and drive for a
seed and run index) and scans at every state; ``write_sim_bag`` writes the scans in the sensor
frame (lidar ``mount_height_m`` above the base, level, x along the yaw) with odometry at every
state and the steer on a Float64 topic; ``write_sim_kitti`` writes the KITTI layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from riskmap.experiments.generate import SimulationConfig, SimulationReport
from riskmap.ingest.frames import Transform, quat_from_yaw
from riskmap.ingest.pointcloud import CloudLayout
from riskmap.sim.expert import ExpertRun
from riskmap.sim.lidar import Lidar, Scan
from riskmap.sim.world import World

START_NS = 1_700_000_000_123_000_000
"""Stamp of a simulated log's first state [ns] (a realistic epoch time, to test precision)."""
ODOM_FRAME, BASE_FRAME, SENSOR_FRAME = "odom", "base_link", "velodyne"
POINTS_TOPIC, ODOM_TOPIC, STEER_TOPIC = "/points", "/odom", "/steer"


@dataclass(frozen=True, eq=False)
class SimLog:
    """One expert run and its scans."""

    config: SimulationConfig
    world: World
    run: ExpertRun
    run_index: int
    scans: list[Scan]
    """One scan per state of ``run.states``, keyed as ``riskmap simulate`` keys them."""

    @property
    def sensor_to_base(self) -> Transform:
        return Transform((0.0, 0.0, self.config.lidar.mount_height_m))

    def stamp(self, step: int) -> int:
        return START_NS + step * round(self.config.expert.dt * 1e9)

    def organized_points(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Scan ``step`` as a real spinning lidar's organized cloud: (points [B * A, 3] [m] in
        the sensor frame, intensity float32 [B * A]), row = beam (0 lowest), column = azimuth
        step, so point ``ring * A + column``; NaN points (intensity 0) where a ray hit nothing.
        B = ``n_beams``, A = ``azimuth_steps`` (32 x 1800 = 57 600 for the default lidar)."""
        scan, lidar = self.scans[step], self.config.lidar
        beams, steps = lidar.n_beams, lidar.azimuth_steps
        column, ring = np.divmod(scan.ray.astype(np.int64), beams)
        slot = ring * steps + column  # [N] row-major position in the organized cloud
        if len(np.unique(slot)) != len(slot):
            raise ValueError(f"scan {step} has more than one return on a ray")
        points = np.full((beams * steps, 3), np.nan)
        intensity = np.zeros(beams * steps, dtype=np.float32)
        points[slot] = self.sensor_points(step)
        intensity[slot] = scan.intensity
        return points, intensity

    def sensor_points(self, step: int) -> np.ndarray:
        """Scan ``step``'s points [N, 3] in the sensor frame [m]."""
        scan = self.scans[step]
        yaw = scan.pose[3]
        c, s = np.cos(yaw), np.sin(yaw)
        rel = scan.points - scan.origin
        return np.column_stack(
            [c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]]
        )


def simulate_log(config: SimulationConfig, seed: int = 0, max_steps: int | None = None) -> SimLog:
    """The first accepted run of split ``train`` (runs as ``simulate`` draws them), scanned at
    every state (at most ``max_steps`` states kept)."""
    from riskmap.experiments import generate

    report = SimulationReport()
    w_seed = generate.world_seed(seed, "train", 0)
    world, plan_grid, cost, lethal = generate.world_and_plan(w_seed, config.world)
    lidar = Lidar(config.lidar)
    for run_index in range(config.runs_per_world):
        rng = np.random.default_rng([seed, 0, run_index])
        run = generate.expert_run(world, plan_grid, cost, lethal, config, rng, report)
        if run is None:
            continue
        if max_steps is not None:
            run = ExpertRun(run.states[:max_steps], run.route, run.reached, run.entered_lethal)
        scans = [
            lidar.scan(world, (s[0], s[1], None, s[2]), index=run_index * 100_000 + k)
            for k, s in enumerate(run.states)
        ]
        return SimLog(config, world, run, run_index, scans)
    raise ValueError(f"no accepted run in world {w_seed} within {config.runs_per_world} tries")


def write_sim_bag(
    path: str | Path,
    kind: str,
    log: SimLog,
    *,
    layout: CloudLayout | None = None,
    tf_static: bool = True,
    steer: bool = True,
    steps: range | None = None,
    offset: tuple[float, float] = (0.0, 0.0),
    organized: bool = False,
) -> Path:
    """Write ``log`` as a bag of ``kind`` (``"ros1"``, ``"sqlite3"``, ``"mcap"``); return its path.

    tf_static: record the sensor-to-base transform on /tf_static (else the reader must be told).
    organized: write each scan as the lidar's full n_beams x azimuth_steps organized cloud, NaN
    where a ray hit nothing (``SimLog.organized_points``); else only the returns, in one row.
    offset: (x, y) [m] added to every odometry position (the world moved, e.g. to UTM-sized
    coordinates); the clouds, in the sensor frame, are unchanged.
    """
    from riskmap.ingest.bagwriter import LogWriter

    layout = layout or CloudLayout(xyz_type="f8")
    states = log.run.states
    steps = steps if steps is not None else range(len(states))
    dt = log.config.expert.dt
    with LogWriter(path, kind) as bag:
        if tf_static:
            bag.tf_static(log.stamp(0), [(BASE_FRAME, SENSOR_FRAME, log.sensor_to_base)])
        for k in range(len(states)):
            s, scan = states[k], log.scans[k]
            rate = (states[min(k + 1, len(states) - 1)][2] - states[max(k - 1, 0)][2]) / (2 * dt)
            bag.odometry(
                ODOM_TOPIC, log.stamp(k), ODOM_FRAME, BASE_FRAME,
                (s[0] + offset[0], s[1] + offset[1], scan.pose[2]), quat_from_yaw(s[2]), s[3],
                rate,
            )  # fmt: skip
            if steer:
                bag.float64(STEER_TOPIC, log.stamp(k), float(s[4]))
            if k in steps and organized:
                points, intensity = log.organized_points(k)
                bag.pointcloud(
                    POINTS_TOPIC, log.stamp(k), SENSOR_FRAME, points, intensity, layout,
                    height=log.config.lidar.n_beams,
                )  # fmt: skip
            elif k in steps:
                bag.pointcloud(
                    POINTS_TOPIC, log.stamp(k), SENSOR_FRAME, log.sensor_points(k),
                    scan.intensity, layout,
                )  # fmt: skip
    return Path(path)


def write_sim_kitti(
    path: str | Path, log: SimLog, offset: tuple[float, float] = (0.0, 0.0)
) -> Path:
    """Write ``log`` as a KITTI odometry folder: velodyne/NNNNNN.bin (float32 x, y, z,
    intensity, sensor frame), poses.txt (sensor pose, 3 x 4 row-major, 17 digits, plus
    ``offset`` (x, y) [m]), calib.txt (Tr = identity) and times.txt [s]."""
    root = Path(path)
    (root / "velodyne").mkdir(parents=True, exist_ok=True)
    rows, times = [], []
    mount = log.config.lidar.mount_height_m
    for k, scan in enumerate(log.scans):
        pts = np.column_stack([log.sensor_points(k), scan.intensity]).astype(np.float32)
        pts.tofile(root / "velodyne" / f"{k:06d}.bin")
        yaw = scan.pose[3]
        c, s = np.cos(yaw), np.sin(yaw)
        m = np.array(
            [
                [c, -s, 0, scan.pose[0] + offset[0]],
                [s, c, 0, scan.pose[1] + offset[1]],
                [0, 0, 1, scan.pose[2] + mount],
            ]
        )
        rows.append(" ".join(f"{v:.17g}" for v in m.ravel()))
        times.append(f"{k * log.config.expert.dt:.9f}")
    (root / "poses.txt").write_text("\n".join(rows) + "\n")
    (root / "times.txt").write_text("\n".join(times) + "\n")
    eye = "1 0 0 0 0 1 0 0 0 0 1 0"
    (root / "calib.txt").write_text(f"P0: {eye}\nTr: {eye}\n")
    return root
