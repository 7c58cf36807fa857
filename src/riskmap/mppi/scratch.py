"""Named work tensors reused across calls, so the torch backend's hot loop allocates nothing.

On this CPU a fresh 600 kB tensor costs about 10x an in-place pass over it (page faults of the
allocator's fresh mappings), so the backend writes every large intermediate into one of these.
"""

from __future__ import annotations

import torch


class Scratch:
    """Work tensors by name on one device; a name asked with a new shape or dtype is reallocated.

    What is handed out is overwritten by the next user of the same name: never return one from a
    solve (the solution's arrays are allocated per solve).
    """

    def __init__(self, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        self._tensors: dict[str, torch.Tensor] = {}

    def get(self, name: str, shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        """An uninitialised tensor [shape] of dtype, the same storage on every call alike."""
        tensor = self._tensors.get(name)
        if tensor is None or tuple(tensor.shape) != tuple(shape) or tensor.dtype != dtype:
            tensor = torch.empty(shape, dtype=dtype, device=self.device)
            self._tensors[name] = tensor
        return tensor
