"""Control noise of the MPPI samples: the OU-style integrated low-pass process, or plain Gaussian.

Both are one recursion, settled at construction into four coefficient rows so neither backend
branches on the noise kind in its hot loop. Per sample, with n_j standard normal draws
(``random.py``) and eps_{-1} = 0:

    dz_{-1} = init * n_0
    dz_t    = alpha * dz_{t-1} + drive * n_{t+1}
    eps_t   = clip(keep * eps_{t-1} + dz_t, u_min - u_nom_t, u_max - u_nom_t)

OU (``NoiseConfig.kind == "ou"``): init = sigma K / T, drive = (1 - alpha) sigma dK / T, keep = 1,
which is the authors' process (REFERENCE_NOTES 1) except that eps_0 is already perturbed.
Gaussian: init = 0, alpha = 0, drive = sigma, keep = 0, so eps_t = clip(sigma n_t, ...).
"""

from __future__ import annotations

import numpy as np
import torch

from riskmap.mppi.config import NoiseConfig
from riskmap.mppi.random import normals_torch

INIT, DRIVE, ALPHA, KEEP = range(4)


def noise_coefficients(noise: NoiseConfig, horizon: int) -> np.ndarray:
    """float64 [4, 2]: rows (init, drive, alpha, keep), columns (v_target, delta_target)."""
    sigma = np.asarray(noise.sigma, dtype=np.float64)
    if noise.kind == "ou":
        rows = [
            sigma * noise.ou_scale / horizon,
            (1.0 - noise.alpha) * sigma * noise.d_ou_scale / horizon,
            np.full(2, noise.alpha),
            np.ones(2),
        ]
    else:
        rows = [np.zeros(2), sigma, np.zeros(2), np.zeros(2)]
    return np.stack(rows)


def draws_per_sample(horizon: int) -> int:
    """Normal draws per sample: 2 initial rates + 2 per step."""
    return 2 + 2 * horizon


def sample_controls(
    u_nom: torch.Tensor,
    coefficients: torch.Tensor,
    u_min: torch.Tensor,
    u_max: torch.Tensor,
    iteration_key: int,
    num_samples: int,
    constants: torch.Tensor,
    first_problem: int = 0,
) -> torch.Tensor:
    """Sampled controls u_nom + eps, within [u_min, u_max]: [B, K, T, 2].

    u_nom: [B, T, 2]; coefficients: [4, 2] (``noise_coefficients``); u_min, u_max: [2];
    first_problem: problem b draws the noise of problem first_problem + b.
    """
    B, T, _ = u_nom.shape
    draws = normals_torch(
        iteration_key, B, num_samples, draws_per_sample(T), constants, first_problem
    )
    draws = draws.to(u_nom.dtype)  # [B, K, 2 + 2T]
    dz = coefficients[INIT] * draws[..., 0:2]  # [B, K, 2]
    driving = draws[..., 2:].reshape(B, num_samples, T, 2)  # [B, K, T, 2]
    eps = torch.zeros_like(dz)
    controls = []
    for t in range(T):
        dz = coefficients[ALPHA] * dz + coefficients[DRIVE] * driving[:, :, t]
        lo = (u_min - u_nom[:, t])[:, None]  # [B, 1, 2]
        hi = (u_max - u_nom[:, t])[:, None]
        eps = torch.minimum(torch.maximum(coefficients[KEEP] * eps + dz, lo), hi)
        controls.append(u_nom[:, t, None] + eps)
    return torch.stack(controls, dim=2)
