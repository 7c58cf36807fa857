"""MPPI importance weights and the choice of temperature.

w_k = exp(-(c_k - c_min) / lambda) / sum_j exp(-(c_j - c_min) / lambda), the softmin of the sample
costs (Williams et al. 2017; the authors' update). Subtracting c_min changes nothing but keeps the
exponentials in range; terms below exp(-EXP_UNDERFLOW) are flushed to 0. The effective sample size
is ESS = 1 / sum w_k^2, between 1 (one sample carries all weight) and K (uniform).

``temperature_for_ess`` picks lambda per problem so the ESS reaches a target: the ESS grows
monotonically with lambda, so a bisection on log(lambda) over
mean(c - c_min) * exp(+-LOG_LAMBDA_SPAN) finds it. The fused kernel mirrors these functions.
"""

from __future__ import annotations

import torch

from riskmap.mppi.kernel_weights import BISECTION_STEPS, EXP_UNDERFLOW, LOG_LAMBDA_SPAN


def softmin_weights(costs: torch.Tensor, temperature: torch.Tensor) -> torch.Tensor:
    """Weights [B, K] of costs [B, K] at temperature [B] (> 0); each row sums to 1."""
    z = (costs - costs.amin(dim=1, keepdim=True)) / temperature[:, None]
    w = torch.where(z < EXP_UNDERFLOW, torch.exp(-z), torch.zeros_like(z))
    return w / w.sum(dim=1, keepdim=True)


def effective_sample_size(weights: torch.Tensor) -> torch.Tensor:
    """ESS [B] = 1 / sum_k w_k^2 of normalized weights [B, K]."""
    return 1.0 / (weights * weights).sum(dim=1)


def temperature_for_ess(
    costs: torch.Tensor, target_ess: float, fallback: float, bits_per_round: int = 1
) -> torch.Tensor:
    """lambda [B] at which the softmin weights of costs [B, K] have ESS ``target_ess`` samples.

    Problems whose samples all cost the same get ``fallback`` (any lambda gives ESS = K).
    bits_per_round: the search settles this many of the BISECTION_STEPS bits of log(lambda) per
    round by testing the 2^bits - 1 interior points of the bracket at once (1: plain bisection;
    more: fewer, larger passes, the same dyadic grid and so the same lambda up to rounding).
    """
    if bits_per_round < 1 or BISECTION_STEPS % bits_per_round:
        raise ValueError(
            f"bits_per_round must divide BISECTION_STEPS = {BISECTION_STEPS}, got {bits_per_round}"
        )
    excess = costs - costs.amin(dim=1, keepdim=True)  # [B, K]
    spread = excess.mean(dim=1)  # [B]
    flat = ~(spread > 0)
    log_spread = torch.log(torch.where(flat, torch.ones_like(spread), spread))
    lo = log_spread - LOG_LAMBDA_SPAN
    fan = 2**bits_per_round
    steps = torch.arange(1, fan, dtype=costs.dtype, device=costs.device)  # [fan - 1]
    width = 2.0 * LOG_LAMBDA_SPAN
    for _ in range(BISECTION_STEPS // bits_per_round):
        width /= fan
        scale = torch.exp(-(lo[:, None] + width * steps))  # 1 / lambda at the interior points
        z = excess[:, None, :] * scale[:, :, None]  # [B, fan - 1, K]
        w = torch.where(z < EXP_UNDERFLOW, torch.exp(-z), 0.0)
        below = w.sum(dim=2) ** 2 < target_ess * torch.linalg.vecdot(w, w)  # ESS grows with lambda
        lo = lo.add(below.sum(dim=1), alpha=width)
    return torch.where(flat, torch.full_like(spread, fallback), torch.exp(lo + width))
