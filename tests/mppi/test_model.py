"""The bicycle model against hand-integrated motion, its limits, and its two implementations."""

import math

import numpy as np
import pytest
import torch

from riskmap.mppi.config import BicycleConfig, MPPIConfig
from riskmap.mppi.model import kernel_params, rollout, rollout_kernel

DT = 0.1


def _rollout_both(model: BicycleConfig, x0: np.ndarray, controls: np.ndarray):
    """(torch reference, numba kernel) rollouts in float64: [B, T, 5] each."""
    ref = rollout(torch.from_numpy(x0), torch.from_numpy(controls), DT, model).numpy()
    out = np.empty((*controls.shape[:2], 5))
    rollout_kernel(x0, controls, kernel_params(model, DT, np.float64), out)
    return ref, out


def test_straight_line_at_constant_speed() -> None:
    model = BicycleConfig()
    x0 = np.array([[1.0, -2.0, math.pi / 6, 5.0, 0.0]])
    controls = np.tile([5.0, 0.0], (1, 20, 1))
    for states in _rollout_both(model, x0, controls):
        t = DT * np.arange(1, 21)
        np.testing.assert_allclose(
            states[0, :, 0], 1.0 + 5.0 * t * math.cos(math.pi / 6), atol=1e-12
        )
        np.testing.assert_allclose(
            states[0, :, 1], -2.0 + 5.0 * t * math.sin(math.pi / 6), atol=1e-12
        )
        np.testing.assert_allclose(
            states[0, :, 2:], np.tile([math.pi / 6, 5.0, 0.0], (20, 1)), atol=1e-12
        )


def test_circle_of_radius_l_over_tan_delta() -> None:
    """Constant v and steer: the states lie on a circle of radius L / tan(delta) (to O(dt^2))."""
    model = BicycleConfig()
    v, delta = 5.0, 0.3
    x0 = np.array([[0.0, 0.0, 0.0, v, delta]])
    controls = np.tile([v, delta], (1, 200, 1))
    radius = model.wheelbase / math.tan(delta)
    omega = v / radius
    # The midpoint rule moves along chords of length v dt at the mid heading: the vertices of a
    # regular polygon inscribed in a circle of radius v dt / (2 sin(omega dt / 2)). Starting at
    # the origin heading +x and turning left, that circle is centred at (0, chord_radius).
    chord_radius = v * DT / (2.0 * math.sin(omega * DT / 2.0))
    centre = np.array([0.0, chord_radius])
    for states in _rollout_both(model, x0, controls):
        distance = np.linalg.norm(states[0, :, :2] - centre, axis=1)
        np.testing.assert_allclose(distance, chord_radius, rtol=1e-10)
        assert abs(chord_radius - radius) / radius < 2e-4
        np.testing.assert_allclose(states[0, :, 2], omega * DT * np.arange(1, 201), rtol=1e-12)


def test_speed_follows_first_order_setpoint() -> None:
    """v' = K_v (v_t - v) under RK2: v_{n+1} - v_t = (1 - z + z^2/2)(v_n - v_t), z = K_v dt."""
    model = BicycleConfig()
    x0 = np.array([[0.0, 0.0, 0.0, 2.0, 0.0]])
    controls = np.tile([10.0, 0.0], (1, 30, 1))
    z = model.k_v * DT
    factor = 1.0 - z + z * z / 2.0
    expected = 10.0 - 8.0 * factor ** np.arange(1, 31)
    for states in _rollout_both(model, x0, controls):
        np.testing.assert_allclose(states[0, :, 3], expected, rtol=1e-12)


def test_steer_rate_limit_holds() -> None:
    model = BicycleConfig()
    x0 = np.zeros((1, 5))
    x0[0, 3] = 5.0
    controls = np.tile([5.0, 0.5], (1, 10, 1))
    for states in _rollout_both(model, x0, controls):
        # Far from the target the rate limit binds: delta grows by exactly rate * dt per step.
        np.testing.assert_allclose(
            states[0, :, 4], model.steer_rate_limit * DT * np.arange(1, 11), atol=1e-12
        )


@pytest.mark.parametrize("preset", [MPPIConfig.irl, MPPIConfig.mpc])
def test_limits_hold_under_random_controls(preset) -> None:
    """Whatever the controls, speed and steer stay within the limits (from inside them)."""
    config = preset()
    model, rng = config.model, np.random.default_rng(0)
    B, T = 64, config.horizon
    x0 = np.column_stack(
        [
            rng.normal(0, 10, (B, 3)),
            rng.uniform(model.v_min, model.v_max, B),
            rng.uniform(-model.steer_limit, model.steer_limit, B),
        ]
    )
    controls = rng.normal(0.0, 20.0, (B, T, 2))  # far outside the limits
    out = np.empty((B, T, 5))
    rollout_kernel(x0, controls, kernel_params(model, config.dt, np.float64), out)
    ref = rollout(torch.from_numpy(x0), torch.from_numpy(controls), config.dt, model).numpy()
    for states in (out, ref):
        assert np.all(states[..., 3] >= model.v_min - 1e-9)
        assert np.all(states[..., 3] <= model.v_max + 1e-9)
        assert np.all(np.abs(states[..., 4]) <= model.steer_limit + 1e-9)
        steer_rate = np.abs(np.diff(np.concatenate([x0[:, None, 4], states[..., 4]], 1), axis=1))
        assert np.all(steer_rate <= model.steer_rate_limit * config.dt + 1e-9)
    np.testing.assert_allclose(out, ref, atol=1e-9)


def test_steer_outside_the_limit_relaxes_back() -> None:
    model = BicycleConfig()
    x0 = np.array([[0.0, 0.0, 0.0, 5.0, 0.8]])
    controls = np.tile([5.0, 0.52], (1, 40, 1))
    for states in _rollout_both(model, x0, controls):
        assert np.all(np.diff(states[0, :, 4]) < 0)
        assert states[0, -1, 4] >= model.steer_limit - 1e-12


def test_kernel_params_are_typed() -> None:
    params = kernel_params(BicycleConfig(), 0.1, np.float32)
    assert params.dtype == np.float32
