"""RollingMapper: the feature map of the last few registered scans, for closed loop and datasets.

Algorithm 4 aggregates a buffer P_b of registered scans with a point-cloud skip k_p:
``P = union over i of P_b[i * k_p]``. Here the buffer holds the last ``n_scans`` scans and the map
uses every ``skip``-th of them counted back from the newest, so the newest scan is always in it:
with n_scans = 10 and skip = 3, scans -1, -4, -7, -10 (newest = -1).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from riskmap.mapping.features import Features, MapConfig, build_features, check_points, check_pose


class RollingMapper:
    """Holds the last ``n_scans`` registered scans and builds their map on request.

    config: the map to build. n_scans: buffer length [scans], >= 1. skip: the paper's k_p, use
    every skip-th buffered scan counting back from the newest, >= 1.
    """

    def __init__(self, config: MapConfig, n_scans: int, skip: int = 1) -> None:
        if not isinstance(config, MapConfig):
            raise ValueError(f"config must be a MapConfig, got {type(config)}")
        for name, value in (("n_scans", n_scans), ("skip", skip)):
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self.config = config
        self.n_scans = int(n_scans)
        self.skip = int(skip)
        self._scans: deque[np.ndarray] = deque(maxlen=self.n_scans)
        self._pose: tuple[float, float, float, float] | None = None

    def __len__(self) -> int:
        """Scans currently buffered (at most ``n_scans``)."""
        return len(self._scans)

    def add(self, points: Any, pose: Any) -> None:
        """Buffer one registered scan, dropping the oldest when full.

        points: [N, C >= 3] world-frame xyz [m], float32/float64 (columns past z are not kept).
        pose: [4] vehicle (x [m], y [m], z [m], yaw [rad]) at this scan; the newest pose centres
        the map.
        """
        pts = check_points(points)
        p = check_pose(pose)
        self._scans.append(np.array(pts[:, :3], copy=True))
        self._pose = p

    def clear(self) -> None:
        """Forget every buffered scan and the last pose."""
        self._scans.clear()
        self._pose = None

    def selected(self) -> list[np.ndarray]:
        """The buffered scans the map uses: newest first, every ``skip``-th; each [N_i, 3]."""
        return list(self._scans)[::-1][:: self.skip]

    def features(self, pose: Any = None) -> Features:
        """The map of the selected scans around ``pose`` (default: the newest scan's pose).

        With no scan buffered, ``pose`` is required and the map is all unknown.
        """
        if pose is None:
            if self._pose is None:
                raise ValueError("pose is required while no scan has been added")
            pose = self._pose
        scans = self.selected()
        points = np.concatenate(scans) if scans else np.empty((0, 3))
        return build_features(points, pose, self.config)
