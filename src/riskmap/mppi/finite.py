"""The solver's finiteness checks, cheap on the small CPU arrays of one solve.

``MPPI.solve`` checks its inputs and its solution for NaN and inf on every call: eight checks,
which through torch cost about 30 us each on this CPU (dispatch, not arithmetic: the arrays
hold at most a costmap), 0.3 ms of an 8 ms solve; NumPy's take a tenth of that.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

_NUMPY_FLOATS = (torch.float32, torch.float64)


def all_finite(value: Any) -> bool:
    """Whether every entry of value (a NumPy array or torch tensor, any shape) is finite.

    CPU float32 / float64 tensors are read through NumPy (a view, no copy); other tensors
    (another device or dtype) are checked by torch.
    """
    if isinstance(value, torch.Tensor):
        if value.device.type != "cpu" or value.dtype not in _NUMPY_FLOATS:
            return bool(torch.isfinite(value).all())
        value = value.detach().numpy()
    return bool(np.isfinite(value).all())
