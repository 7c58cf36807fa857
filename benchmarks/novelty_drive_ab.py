"""Drive A/B: the costmap stage's CPU time with the 552d7ee novelty prior against this one, same
process alternating (the drives engineer's harness), the novelty window forced to WINDOW.

    python benchmarks/novelty_drive_ab.py SECONDS WINDOW OUT.json RUN OLD_NOVELTY.py

SECONDS: simulated driving per drive [s] (course 1 of the demo preset, nu 0.9); RUN: a trained
run folder; OLD_NOVELTY.py: ``git show 552d7ee:src/riskmap/costmaps/novelty.py``.
"""

import importlib.util
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from riskmap.costmaps import registry
from riskmap.eval import closed_loop
from riskmap.eval.closed_loop import navigate
from riskmap.eval.course import RouteMap, hazard_map, make_course
from riskmap.eval.nav_config import NavigationConfig
from riskmap.mapping.features import FEATURE_NAMES
from riskmap.sim import World, WorldConfig

if len(sys.argv) != 6:
    sys.exit(__doc__)
spec = importlib.util.spec_from_file_location("novelty_old", sys.argv[5])
old = importlib.util.module_from_spec(spec)
spec.loader.exec_module(old)
RUN = sys.argv[4]
config = replace(NavigationConfig.from_preset("demo"), threads=1, max_time_s=float(sys.argv[1]))
context = registry.MethodContext(
    feature_names=tuple(FEATURE_NAMES), features_from="nav", run=Path(RUN)
)
cm, _ = registry.get("learned").build(context)
world = World.generate(1, WorldConfig.from_preset(config.course.world_preset))
routes = RouteMap.of(world)
hazards = hazard_map(world, config.safety.footprint_m)
course = make_course(world, config.course, np.random.default_rng(1), routes)
new = cm.net.novelty
new.window = int(sys.argv[2])
before = old.NoveltyPrior(
    12, len(new.slopes), new.centroids.shape[0], new.quantile, new.max_std, new.window
)
before.load_state_dict(new.state_dict())
closed_loop.time = SimpleNamespace(perf_counter=time.process_time)
out = {"before_552d7ee": [], "after": []}
final = {}
load0 = os.getloadavg()[0]
for name in ("before_552d7ee", "after", "after", "before_552d7ee"):
    cm.net.novelty = new if name == "after" else before
    r = navigate(world, course, cm, 0.9, config, 0, hazards, routes)
    out[name].append(round(r.stage_wall_s["costmap"], 3))
    final.setdefault(name, []).append(r.states[-1].tolist())
    print(name, {k: round(v, 2) for k, v in r.stage_wall_s.items()}, len(r.states), flush=True)
res = {
    "costmap_stage_cpu_s": out,
    "same_final_state": final["after"][0] == final["before_552d7ee"][0] == final["after"][1],
    "steps": len(r.states),
    "max_time_s": float(sys.argv[1]),
    "novelty_window": new.window,
    "nu": 0.9,
    "course_seed": 1,
    "threads": 1,
    "torch_threads": torch.get_num_threads(),
    "load_average_1min": {"before": load0, "after": os.getloadavg()[0]},
}
print(json.dumps(res))
Path(sys.argv[3]).write_text(json.dumps(res, indent=2) + "\n")
