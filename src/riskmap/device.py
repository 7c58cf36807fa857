"""Which torch device a command runs on: ``--device {cpu,cuda,cuda:N}``, checked once.

``resolve_device`` turns the flag's text into a ``torch.device`` or a ValueError naming the
value and what is allowed (an unknown name, CUDA on a machine without it, a GPU index beyond
the machine's count); ``mppi_backend`` names the MPPI backend for a device (the numba kernel on
the CPU, the torch backend on that device otherwise).
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import torch

DEVICE_CHOICES = "cpu, cuda, cuda:N (N a GPU index)"
"""What ``--device`` accepts, as error messages name it."""
_PATTERN = re.compile(r"^(cpu|cuda)(?::(\d+))?$")


def resolve_device(value: object, name: str = "--device") -> torch.device:
    """The torch device ``value`` ("cpu", "cuda", "cuda:N" or a ``torch.device``) names.

    ValueError naming ``name`` and the value: for any other text, "cpu:N", CUDA where
    ``torch.cuda.is_available()`` is False, or cuda:N with N >= ``torch.cuda.device_count()``.
    """
    import torch

    text = str(value).strip().lower() if isinstance(value, str | torch.device) else None
    match = _PATTERN.match(text) if text is not None else None
    if match is None or (match.group(1) == "cpu" and match.group(2) is not None):
        raise ValueError(f"{name} must be one of {DEVICE_CHOICES}, got {value!r}")
    if match.group(1) == "cpu":
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise ValueError(
            f"{name} {value!r} needs CUDA, but this machine has none (torch "
            f"{torch.__version__}, torch.cuda.is_available() is False); pass {name} cpu"
        )
    count = torch.cuda.device_count()
    index = match.group(2)
    if index is not None and int(index) >= count:
        raise ValueError(
            f"{name} {value!r}: this machine has {count} CUDA device(s), cuda:0 .. cuda:{count - 1}"
        )
    return torch.device("cuda", int(index) if index is not None else 0)


def mppi_backend(device: torch.device) -> Literal["numba", "torch"]:
    """The MPPI backend on ``device``: "numba" (the fused CPU kernel) on the CPU, else "torch"
    (run on that device)."""
    return "numba" if device.type == "cpu" else "torch"


__all__ = ["DEVICE_CHOICES", "mppi_backend", "resolve_device"]
