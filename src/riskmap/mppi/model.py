"""Kinematic bicycle model with setpoint dynamics (the paper's appendix equation).

State x = [x, y, yaw, v, delta] ([m, m, rad, m/s, rad]), control u = [v_target, delta_target]
([m/s, rad]):

    x' = v cos(yaw),  y' = v sin(yaw),  yaw' = v tan(delta) / L,
    v' = K_v (v_target - v),  delta' = clip(K_delta (delta_target - delta), +-steer_rate_limit).

Integration: explicit midpoint (RK2) over a step dt with the control held constant, as the authors'
code does. Controls are clipped to their limits before they reach the model. For z = K dt < 2 the
RK2 response of a first-order setpoint is monotone (its amplification 1 - z + z^2 / 2 lies in
(0, 1), and the rate clip only slows it), so speed and steer never overshoot their targets and the
steer state never leaves the steer limit: the authors' "beyond the limit delta' may only point
inward" rule holds without a branch. The state itself is never clamped; an initial steer outside
the limit relaxes back. A rollout returns the T states after x0.

Two implementations, tested against each other and against hand-integrated motion:
- ``step`` / ``rollout`` in torch (any device), the reference and the torch backend's model;
- ``rk2_step`` for the fused numba kernel (which runs its halves ``rk2_midpoint`` and
  ``rk2_finish`` as separate lane loops). It carries (cos yaw, sin yaw) and advances them by
  exact rotation with polynomial sin/cos of the small per-step yaw increment (and tan(delta) as a
  Pade approximant), so the hot loop calls no transcendental function and vectorizes; its
  products and sums are fused multiply-adds (one rounding each, 14% off the irl solve). Both are
  exact to float64 rounding over the model's working range (``_sincos_small``, ``_tan``); initial
  steer beyond ``STEER_STATE_LIMIT_RAD`` is refused because ``_tan`` is checked only inside it.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import torch

from riskmap.mppi.config import BicycleConfig
from riskmap.mppi.intrinsics import fma

STATE_DIM = 5
CONTROL_DIM = 2
X, Y, YAW, V, DELTA = range(STATE_DIM)

# Offsets into the flat parameter array of the numba kernel (see ``kernel_params``).
P_DT, P_HALF_DT, P_INV_L, P_KV, P_KD, P_RATE, P_VMIN, P_VMAX, P_DMAX = range(9)
P_SIN = 9  # 5 coefficients of sin(a) / a in a^2
P_COS = 14  # 6 coefficients of cos(a) in a^2
P_TAN_NUM = 20  # 4 coefficients of the [7/6] Pade numerator of tan(d) / d in d^2
P_TAN_DEN = 24  # 4 coefficients of its denominator
NUM_PARAMS = 28
_SIN_COEFFS = [(-1.0) ** n / math.factorial(2 * n + 1) for n in range(5)]
_COS_COEFFS = [(-1.0) ** n / math.factorial(2 * n) for n in range(6)]
_TAN_NUM = [1.0, -17325.0 / 135135.0, 378.0 / 135135.0, -1.0 / 135135.0]
_TAN_DEN = [1.0, -62370.0 / 135135.0, 3150.0 / 135135.0, -28.0 / 135135.0]


def kernel_params(model: BicycleConfig, dt: float, dtype: type[np.floating]) -> np.ndarray:
    """The model's scalars and polynomial coefficients as one flat array of the solve's dtype."""
    params = np.zeros(NUM_PARAMS, dtype=dtype)
    params[P_DT], params[P_HALF_DT] = dt, dt / 2.0
    params[P_INV_L] = 1.0 / model.wheelbase
    params[P_KV], params[P_KD], params[P_RATE] = model.k_v, model.k_delta, model.steer_rate_limit
    params[P_VMIN], params[P_VMAX], params[P_DMAX] = model.v_min, model.v_max, model.steer_limit
    params[P_SIN : P_SIN + 5] = _SIN_COEFFS
    params[P_COS : P_COS + 6] = _COS_COEFFS
    params[P_TAN_NUM : P_TAN_NUM + 4] = _TAN_NUM
    params[P_TAN_DEN : P_TAN_DEN + 4] = _TAN_DEN
    return params


@numba.njit(inline="always")
def _sincos_small(a, p):
    """(sin a, cos a) of a small angle by Taylor polynomials (degree 9 / 10), Horner steps as
    fused multiply-adds (one rounding each).

    Errors: below 5e-14 for |a| <= 0.3 rad (the irl preset's largest step rotation is 0.29 rad),
    1e-11 at 0.5 rad, 3e-8 at 1 rad.
    """
    a2 = a * a
    sin_over_a = fma(a2, p[P_SIN + 4], p[P_SIN + 3])
    sin_over_a = fma(a2, sin_over_a, p[P_SIN + 2])
    sin_over_a = fma(a2, sin_over_a, p[P_SIN + 1])
    sin_over_a = fma(a2, sin_over_a, p[P_SIN])
    cos_a = fma(a2, p[P_COS + 5], p[P_COS + 4])
    cos_a = fma(a2, cos_a, p[P_COS + 3])
    cos_a = fma(a2, cos_a, p[P_COS + 2])
    cos_a = fma(a2, cos_a, p[P_COS + 1])
    cos_a = fma(a2, cos_a, p[P_COS])
    return a * sin_over_a, cos_a


@numba.njit(inline="always")
def _tan(d, p):
    """tan(d) by the [7/6] Pade approximant, Horner steps as fused multiply-adds: relative error
    below 1e-15 for |d| <= 0.6 rad, 1e-11 at 1 rad (``STEER_STATE_LIMIT_RAD``)."""
    d2 = d * d
    num = fma(d2, p[P_TAN_NUM + 3], p[P_TAN_NUM + 2])
    num = fma(d2, fma(d2, num, p[P_TAN_NUM + 1]), p[P_TAN_NUM])
    den = fma(d2, p[P_TAN_DEN + 3], p[P_TAN_DEN + 2])
    den = fma(d2, fma(d2, den, p[P_TAN_DEN + 1]), p[P_TAN_DEN])
    return d * num / den


@numba.njit(inline="always")
def _rates(v, delta, v_target, delta_target, p):
    """(yaw', v', delta') of the setpoint bicycle."""
    yaw_rate = v * _tan(delta, p) * p[P_INV_L]
    v_rate = p[P_KV] * (v_target - v)
    delta_rate = min(max(p[P_KD] * (delta_target - delta), -p[P_RATE]), p[P_RATE])
    return yaw_rate, v_rate, delta_rate


@numba.njit(inline="always")
def rk2_midpoint(cos_yaw, sin_yaw, v, delta, v_target, delta_target, p):
    """The first half of ``rk2_step``: (cos_mid, sin_mid, v_mid, delta_mid) at t + dt / 2."""
    half = p[P_HALF_DT]
    w1, dv1, dd1 = _rates(v, delta, v_target, delta_target, p)
    s_half, c_half = _sincos_small(w1 * half, p)
    cos_mid = fma(cos_yaw, c_half, -(sin_yaw * s_half))
    sin_mid = fma(sin_yaw, c_half, cos_yaw * s_half)
    return cos_mid, sin_mid, fma(half, dv1, v), fma(half, dd1, delta)


@numba.njit(inline="always")
def rk2_finish(x, y, yaw, cos_yaw, sin_yaw, v, delta, mid, v_target, delta_target, p):
    """The second half of ``rk2_step`` from mid = ``rk2_midpoint(...)``; returns (x, y, yaw,
    cos_yaw, sin_yaw, v, delta) at t + dt. The fused kernel runs the halves as separate lane
    loops (shorter dependency chains per loop); the composition is ``rk2_step``, bit for bit."""
    cos_mid, sin_mid, v_mid, delta_mid = mid
    w2, dv2, dd2 = _rates(v_mid, delta_mid, v_target, delta_target, p)
    h = p[P_DT]
    s_step, c_step = _sincos_small(w2 * h, p)
    hv = h * v_mid
    return (
        fma(hv, cos_mid, x),
        fma(hv, sin_mid, y),
        fma(h, w2, yaw),
        fma(cos_yaw, c_step, -(sin_yaw * s_step)),
        fma(sin_yaw, c_step, cos_yaw * s_step),
        fma(h, dv2, v),
        fma(h, dd2, delta),
    )


@numba.njit(inline="always")
def rk2_step(x, y, yaw, cos_yaw, sin_yaw, v, delta, v_target, delta_target, p):
    """One midpoint step of dt = p[P_DT]; returns (x, y, yaw, cos_yaw, sin_yaw, v, delta).

    Each a b + c is one fused multiply-add (``intrinsics.fma``: one rounding, one instruction):
    the torch ``step`` rounds twice, so the two agree to float rounding, not bit for bit.
    """
    mid = rk2_midpoint(cos_yaw, sin_yaw, v, delta, v_target, delta_target, p)
    return rk2_finish(x, y, yaw, cos_yaw, sin_yaw, v, delta, mid, v_target, delta_target, p)


@numba.njit(cache=True, error_model="numpy")
def rollout_kernel(x0, controls, p, out):
    """Roll out x0 [B, 5] under controls [B, T, 2] (clipped to limits) into out [B, T, 5]."""
    for b in range(x0.shape[0]):
        x, y, yaw, v, d = x0[b, 0], x0[b, 1], x0[b, 2], x0[b, 3], x0[b, 4]
        c, s = np.cos(yaw), np.sin(yaw)
        for t in range(controls.shape[1]):
            vt = min(max(controls[b, t, 0], p[P_VMIN]), p[P_VMAX])
            dtg = min(max(controls[b, t, 1], -p[P_DMAX]), p[P_DMAX])
            x, y, yaw, c, s, v, d = rk2_step(x, y, yaw, c, s, v, d, vt, dtg, p)
            out[b, t, 0], out[b, t, 1], out[b, t, 2], out[b, t, 3], out[b, t, 4] = x, y, yaw, v, d


def clip_controls(controls: torch.Tensor, model: BicycleConfig) -> torch.Tensor:
    """Controls [..., 2] clipped to [u_min, u_max]."""
    lo = torch.tensor(model.u_min, dtype=controls.dtype, device=controls.device)
    hi = torch.tensor(model.u_max, dtype=controls.dtype, device=controls.device)
    return torch.clamp(controls, lo, hi)


def step(
    state: torch.Tensor, control: torch.Tensor, dt: float, model: BicycleConfig
) -> torch.Tensor:
    """One midpoint step. state: [..., 5], control: [..., 2] (already within limits) -> [..., 5]."""
    x, y, yaw, v, delta = state.unbind(-1)
    v_target, delta_target = control.unbind(-1)
    return torch.stack(
        step_components(x, y, yaw, v, delta, v_target, delta_target, dt, model), dim=-1
    )


def step_components(
    x: torch.Tensor,
    y: torch.Tensor,
    yaw: torch.Tensor,
    v: torch.Tensor,
    delta: torch.Tensor,
    v_target: torch.Tensor,
    delta_target: torch.Tensor,
    dt: float,
    model: BicycleConfig,
) -> tuple[torch.Tensor, ...]:
    """``step`` on unstacked components of equal shape [...]; returns (x, y, yaw, v, delta)."""
    rate = model.steer_rate_limit

    def rates(v_: torch.Tensor, d_: torch.Tensor) -> tuple[torch.Tensor, ...]:
        yaw_rate = v_ * torch.tan(d_) / model.wheelbase
        v_rate = model.k_v * (v_target - v_)
        delta_rate = torch.clamp(model.k_delta * (delta_target - d_), -rate, rate)
        return yaw_rate, v_rate, delta_rate

    half = dt / 2.0
    w1, dv1, dd1 = rates(v, delta)
    yaw_mid = yaw + half * w1
    v_mid = v + half * dv1
    w2, dv2, dd2 = rates(v_mid, delta + half * dd1)
    return (
        x + dt * v_mid * torch.cos(yaw_mid),
        y + dt * v_mid * torch.sin(yaw_mid),
        yaw + dt * w2,
        v + dt * dv2,
        delta + dt * dd2,
    )


def rollout(
    x0: torch.Tensor, controls: torch.Tensor, dt: float, model: BicycleConfig
) -> torch.Tensor:
    """States after each control. x0: [..., 5], controls: [..., T, 2] -> [..., T, 5].

    Controls are clipped to the model's limits first.
    """
    controls = clip_controls(controls, model)
    state = x0
    states = []
    for t in range(controls.shape[-2]):
        state = step(state, controls[..., t, :], dt, model)
        states.append(state)
    return torch.stack(states, dim=-2)
