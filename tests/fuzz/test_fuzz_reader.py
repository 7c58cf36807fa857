"""Any byte flips of a sample file: a clear ValueError naming the file, never a silent load.

A flip that lands in bytes the reader never uses (a zip timestamp, the comment) may load, but
then the sample must be exactly the one written: the data never changes silently.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from riskmap.data import DrivingDataset
from riskmap.data.format import Sample, load_sample, load_sample_info, sample_path

from ..data._synthetic import write_split


@pytest.fixture(scope="module")
def split(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Sample, bytes]:
    root = tmp_path_factory.mktemp("fuzz-reader") / "train"
    path = sample_path(root, write_split(root, 1)[0].sample_id)
    return root, load_sample(path), path.read_bytes()  # as stored (float16 features)


def _same(a: Sample, b: Sample) -> bool:
    return (
        a.sample_id == b.sample_id
        and a.feature_names == b.feature_names
        and a.grid == b.grid
        and a.source == b.source
        and a.time_s == b.time_s
        and np.array_equal(a.features, b.features)
        and np.array_equal(a.expert, b.expert)
        and np.array_equal(a.pose, b.pose)
        and np.array_equal(a.expert_z, b.expert_z)
    )


@given(data=st.data(), n_flips=st.integers(1, 4))
def test_byte_flips_are_caught_naming_the_file(
    split: tuple[Path, Sample, bytes], tmp_path_factory: pytest.TempPathFactory,
    data: st.DataObject, n_flips: int,
) -> None:  # fmt: skip
    root, original, raw = split
    flips = data.draw(
        st.lists(
            st.tuples(st.integers(0, len(raw) - 1), st.integers(1, 255)),
            min_size=n_flips, max_size=n_flips,
        ),
        label="flips (offset, xor)",
    )  # fmt: skip
    work = tmp_path_factory.mktemp("flipped") / "train"
    shutil.copytree(root, work)
    path = sample_path(work, original.sample_id)
    damaged = bytearray(raw)
    for offset, xor in flips:
        damaged[offset] ^= xor
    path.write_bytes(bytes(damaged))
    for read in (load_sample, lambda p: DrivingDataset(work, normalize=False)[0]):
        try:
            loaded = read(path)
        except ValueError as error:
            assert str(path) in str(error) or path.name in str(error), str(error)
            continue
        sample = loaded if isinstance(loaded, Sample) else load_sample(path)
        assert _same(sample, original), f"flips {flips} changed the sample without an error"
    try:
        info = load_sample_info(path)
    except ValueError as error:
        assert str(path) in str(error), str(error)
    else:
        assert info["grid"] == original.grid and np.array_equal(info["expert"], original.expert)
