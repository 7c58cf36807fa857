"""``CachedSamples``: a split's samples kept in memory once loaded, for training's later epochs.

Training reads every training sample once per epoch; reading one from its ``.npz`` (zlib, then
the standardization) costs about 4.7 ms CPU per 12 x 160 x 160 map at 1 thread (README,
Benchmarks), the same work each epoch. ``CachedSamples(samples, max_bytes)`` wraps any indexable
samples (a ``DrivingDataset``): the first read of an index loads it and keeps the item while the
kept features stay within ``max_bytes``; later reads return that same item (so the same values,
bitwise). Past the budget items load as before. Attributes it lacks (``stats``, ``manifest``,
``sample_ids``) are the wrapped samples'.

The items are shared between reads: their consumers (the trainer, the novelty fit) only read
them. Only the loading process holds the cache: a DataLoader with worker processes loads in its
workers, which start afresh each epoch, so ``riskmap train`` caches only with
``--loader-workers 0`` (the default).
"""

from __future__ import annotations

from typing import Any

DEFAULT_CACHE_MB = 2048
"""Default budget of a training run's sample cache [MiB] (``TrainRunConfig.cache_mb``): the
demo's 212 training maps (12 x 160 x 160 float32) take 250 MiB."""


class CachedSamples:
    """Indexable samples, each kept after its first load within a byte budget (module docstring).

    samples: indexable with ``len``; each item a ``DrivingItem`` or a dict with ``features``.
    max_bytes: most bytes of kept items (counted as their tensors' and arrays' sizes), >= 0;
    0 keeps none (every read loads).
    """

    def __init__(self, samples: Any, max_bytes: int) -> None:
        if isinstance(max_bytes, bool) or not (isinstance(max_bytes, int) and max_bytes >= 0):
            raise ValueError(f"max_bytes must be an integer >= 0, got {max_bytes!r}")
        self.samples = samples
        self.max_bytes = max_bytes
        self.kept_bytes = 0
        """Bytes of the items kept so far."""
        self._items: dict[int, Any] = {}

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> Any:
        key = int(index)
        if not -len(self) <= key < len(self):
            raise IndexError(f"sample index {index} out of range for {len(self)} samples")
        key %= len(self)
        item = self._items.get(key)
        if item is None:
            item = self.samples[key]
            size = item_bytes(item)
            if self.kept_bytes + size <= self.max_bytes:
                self._items[key] = item
                self.kept_bytes += size
        return item

    def __getattr__(self, name: str) -> Any:
        if name in ("samples", "_items"):  # not set yet (during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.samples, name)

    @property
    def cached(self) -> int:
        """Items kept."""
        return len(self._items)


def item_bytes(item: Any) -> int:
    """Bytes of an item's tensors and arrays (a ``DrivingItem``'s fields or a dict's values)."""
    values = item.values() if isinstance(item, dict) else (v for _, v in item.items())
    total = 0
    for value in values:
        if hasattr(value, "nbytes"):
            total += int(value.nbytes)
        elif hasattr(value, "element_size") and hasattr(value, "numel"):
            total += int(value.element_size() * value.numel())
    return total


__all__ = ["DEFAULT_CACHE_MB", "CachedSamples", "item_bytes"]
