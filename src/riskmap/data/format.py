"""The riskmap dataset format: one folder per split, one ``.npz`` file per sample.

This module is the one owner of the on-disk layout; ``DatasetWriter`` writes it, ``DrivingDataset``
reads it, and a user with real logs writes the same files (see the README).

Layout of a split folder ``DIR``::

    DIR/manifest.json            what made the split (Manifest); written first, never changed
    DIR/samples/<sample_id>.npz  one sample (Sample): features, expert, pose, grid, ...
    DIR/truth/<sample_id>.npz    its ground truth (Truth), for evaluation only; optional
    DIR/normalization.json       per-channel statistics (training split only; NormalizationStats)

Files whose name starts with ``.`` (the writer's ``.tmp-*`` files) are never samples. A sample's
file is written after its truth file, each atomically (temporary file + rename), so a sample's
presence implies its truth is complete.

Sample ``.npz`` members (all arrays; no pickles):

===============  ======================  ==========================================================
member           dtype [shape]           meaning
===============  ======================  ==========================================================
sample_id        str []                  the file's stem
features         float16 or float32      feature layers, indexed [layer, ix, iy]
                 [C, nx, ny]
feature_names    str [C]                 layer names, in ``features`` order
grid_origin      float64 [2]             GridSpec.origin: world xy of cell (0, 0)'s low corner [m]
grid_resolution  float64 []              GridSpec.resolution [m/cell]
grid_shape       int64 [2]               GridSpec.shape (nx, ny)
expert           float64 [T, 5]          the expert's next T states (x [m], y [m], yaw [rad],
                                         v [m/s], delta [rad]), world frame, every dt_s
pose             float64 [4]             vehicle (x [m], y [m], z [m], yaw [rad]) at map time
time_s           float64 []              time of the map in its source [s]
source           str []                  where it came from ("sim:seed=12", a bag name)
expert_z         float64 [T] (optional)  ground height under each expert state [m, world z]
===============  ======================  ==========================================================

Truth ``.npz`` members: ``cost`` float32 [nx, ny] (finite true traversal cost per cell),
``lethal`` bool [nx, ny] and, optionally, ``terrain`` uint8 [nx, ny] (terrain class ids, names in
``riskmap.sim.config.terrain_class_names``; 255 outside the site), over the sample's grid.

The format is kept by four modules, re-exported here: ``riskmap.data.layout`` (file names, sample
ids, paths), ``riskmap.data.sample`` (the ``Sample`` and ``Truth`` records and their field checks),
``riskmap.data.manifest`` (``Manifest``, ``read_manifest``) and ``riskmap.data.npz`` (reading and
writing the ``.npz`` files).
"""

from riskmap.data.layout import (
    FEATURE_DTYPES,
    FORMAT_VERSION,
    MANIFEST_FILE,
    NORMALIZATION_FILE,
    POSE_DIM,
    SAMPLE_ID_PATTERN,
    SAMPLE_SUFFIX,
    SAMPLES_DIR,
    SPLITS,
    STATE_DIM,
    TRUTH_DIR,
    check_sample_id,
    list_sample_ids,
    sample_path,
    truth_path,
)
from riskmap.data.manifest import Manifest, canonical_json, read_manifest
from riskmap.data.npz import load_sample, load_sample_info, load_truth, save_sample, save_truth
from riskmap.data.sample import Sample, Truth

__all__ = [
    "FEATURE_DTYPES",
    "FORMAT_VERSION",
    "MANIFEST_FILE",
    "NORMALIZATION_FILE",
    "POSE_DIM",
    "SAMPLES_DIR",
    "SAMPLE_ID_PATTERN",
    "SAMPLE_SUFFIX",
    "SPLITS",
    "STATE_DIM",
    "TRUTH_DIR",
    "Manifest",
    "Sample",
    "Truth",
    "canonical_json",
    "check_sample_id",
    "list_sample_ids",
    "load_sample",
    "load_sample_info",
    "load_truth",
    "read_manifest",
    "sample_path",
    "save_sample",
    "save_truth",
    "truth_path",
]
