"""The riskmap dataset format: write, read and describe split folders of driving samples.

``riskmap simulate`` and ``riskmap ingest`` write it (``DatasetWriter``); the learner reads it
(``DrivingDataset``). The layout is documented in ``riskmap.data.format`` and the README.
"""

from riskmap.data.dataset import DrivingDataset, collate
from riskmap.data.difficulty import dataset_difficulty, difficulty
from riskmap.data.format import (
    FORMAT_VERSION,
    Manifest,
    Sample,
    Truth,
    load_sample,
    load_truth,
    read_manifest,
)
from riskmap.data.item import DrivingItem, SampleInfo, as_item
from riskmap.data.normalization import NormalizationStats
from riskmap.data.writer import DatasetWriter

__all__ = [
    "FORMAT_VERSION",
    "DatasetWriter",
    "DrivingDataset",
    "DrivingItem",
    "Manifest",
    "NormalizationStats",
    "Sample",
    "SampleInfo",
    "Truth",
    "as_item",
    "collate",
    "dataset_difficulty",
    "difficulty",
    "load_sample",
    "load_truth",
    "read_manifest",
]
