"""Configuration of the bicycle model and the MPPI solver: frozen dataclasses with presets.

Values follow the paper's appendix tables (model parameters; MPPI parameters) unless a field's
docstring says otherwise. REFERENCE_NOTES 1 lists where the authors' code departs from the tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

STEER_STATE_LIMIT_RAD = 1.0
"""|delta| of an initial state beyond this [rad] is refused: no car steers 57 degrees, and the
fused kernel's polynomial tan is accurate to float32 precision only inside it."""


@dataclass(frozen=True)
class BicycleConfig:
    """Kinematic bicycle with first-order setpoint dynamics on speed and steer (paper eq. kbm)."""

    wheelbase: float = 3.0
    """L [m], rear axle to front axle."""
    k_v: float = 1.0
    """K_v [1/s]: speed tracks v_target as v' = K_v (v_target - v)."""
    k_delta: float = 10.0
    """K_delta [1/s]: steer tracks delta_target as delta' = K_delta (delta_target - delta)."""
    v_min: float = 2.0
    """Lowest speed setpoint [m/s] (IRL table: 2.0)."""
    v_max: float = 15.0
    """Highest speed setpoint [m/s] (IRL table: 15.0)."""
    steer_limit: float = 0.52
    """|delta_target| limit [rad] (paper table: 0.52; the authors' code uses 0.5)."""
    steer_rate_limit: float = 0.2
    """|delta'| limit [rad/s] (paper table, "omega limits": 0.2; the authors' config uses 0.5)."""

    def __post_init__(self) -> None:
        _require_positive(self, "wheelbase", "k_v", "k_delta", "steer_limit", "steer_rate_limit")
        if not (
            math.isfinite(self.v_min) and math.isfinite(self.v_max) and self.v_min < self.v_max
        ):
            raise ValueError(
                f"v_min < v_max required (finite, m/s), got v_min={self.v_min}, v_max={self.v_max}"
            )
        if self.steer_limit >= STEER_STATE_LIMIT_RAD:
            raise ValueError(
                f"steer_limit must be < {STEER_STATE_LIMIT_RAD} rad, got {self.steer_limit}"
            )

    @property
    def u_min(self) -> tuple[float, float]:
        """Lower control limits (v_target [m/s], delta_target [rad])."""
        return (self.v_min, -self.steer_limit)

    @property
    def u_max(self) -> tuple[float, float]:
        """Upper control limits (v_target [m/s], delta_target [rad])."""
        return (self.v_max, self.steer_limit)


@dataclass(frozen=True)
class NoiseConfig:
    """Sampling noise on the controls.

    ``ou``: the authors' integrated low-pass noise. Per sample an initial rate
    dz_0 ~ N(0, (sigma * ou_scale / T)^2); per step dz_t = alpha dz_{t-1} + (1 - alpha) ddz_t with
    ddz_t ~ N(0, (sigma * d_ou_scale / T)^2), and eps_t = clip(eps_{t-1} + dz_t, u_min - u_t,
    u_max - u_t) from eps_{-1} = 0, so the first action is already perturbed (the authors' code
    keeps eps_0 = 0, which with their zero nominal makes every first action [0, 0]).
    ``gaussian``: eps_t = clip(sigma * n_t, u_min - u_t, u_max - u_t), n_t i.i.d. standard normal.
    """

    kind: Literal["ou", "gaussian"] = "ou"
    """Which noise process to sample."""
    sigma: tuple[float, float] = (1.0, 0.1)
    """Per-control scale (v_target [m/s], delta_target [rad]) (paper table: diag(1.0, 0.1))."""
    alpha: float = 0.9
    """OU low-pass coefficient in [0, 1) (paper table: 0.9)."""
    ou_scale: float = 10.0
    """Initial-rate scale K, relative to T (paper table: 10)."""
    d_ou_scale: float = 5.0
    """Driving-noise scale dK, relative to T (paper table: 5)."""

    def __post_init__(self) -> None:
        if self.kind not in ("ou", "gaussian"):
            raise ValueError(f"noise kind must be 'ou' or 'gaussian', got {self.kind!r}")
        if len(self.sigma) != 2 or not all(math.isfinite(s) and s >= 0 for s in self.sigma):
            raise ValueError(f"sigma must be two finite numbers >= 0, got {self.sigma!r}")
        if not 0.0 <= self.alpha < 1.0:
            raise ValueError(f"alpha must be in [0, 1), got {self.alpha}")
        if self.ou_scale < 0 or self.d_ou_scale < 0:
            raise ValueError(
                f"ou_scale and d_ou_scale must be >= 0, got {self.ou_scale}, {self.d_ou_scale}"
            )


@dataclass(frozen=True)
class MPPIConfig:
    """A batched MPPI solve: K samples over T steps of dt, `iterations` updates per solve."""

    num_samples: int = 2048
    """K, sampled control sequences per problem."""
    horizon: int = 75
    """T, steps per sequence; the rollout returns the T states after x0."""
    dt: float = 0.1
    """Step [s]."""
    iterations: int = 10
    """MPPI updates per solve."""
    goal_weight: float = 20.0
    """kappa [cost/m]: weight of ||p(x_T) - goal|| (paper eq. 4; IRL 20, MPC 10)."""
    goal_heading_weight: float = 0.0
    """[cost] weight of 1 - cos(yaw_T - goal_yaw), the final heading's miss of the goal's
    heading; > 0 needs goals [B, 3] (x, y, yaw). 0: the paper's position-only goal. The sample's
    goal is the expert's last state, so its heading is known offline. Off in the presets: on
    held-out seeds 41 + 43 it helps the all-zero costmap as much as the oracle (30: headroom
    1.20 / 1.22 against 1.21 / 1.21; 100: 1.10 / 1.14; README, Table I)."""
    cost_per_metre: bool = False
    """Pay the costmap per metre travelled: step t costs C[cell(x_t)] v_t dt (v_t [m/s] the
    speed of state t) instead of C[cell(x_t)] per step (the paper's eq. 4, a price per second,
    which rewards crossing costly ground fast). The expert prices its route per metre. Off in
    the presets: alone it changes no headroom (1.21 / 1.19 on held-out seeds 41 / 43 against
    1.21 / 1.21), with ``route_guide`` 1.81 against 1.77 (seeds 41 + 43), and per metre a
    constant added to a costmap is a length price, so the ensembles' anchored levels (median 0,
    half the cells negative) would change the plans; so a per-metre solve floors each map
    (``cost.floored``: its minimum subtracted), and ``length_weight`` alone prices length."""
    length_weight: float = 0.0
    """[cost/m] price of a metre travelled: step t adds length_weight v_t dt (the expert's
    ``length_cost``). 0: no term (the paper's eq. 4)."""
    route_guide: bool = False
    """Start a solve without a warm start from a drive along the cheapest route from x0 to the
    goal on the costmap (``riskmap.mppi.guide``: Dijkstra, each metre priced as the objective
    prices it plus ``route_length_cost``; pure pursuit along it where it bends, then
    ``route_iterations`` MPPI iterations on the costmap plus ``route_weight`` per metre off the
    route; hold where cheaper) instead of holding x0's speed and steer, so the samples explore
    around the costmap's cheapest way to the goal. On in the ``irl`` preset."""
    route_length_cost: float = 0.5
    """[cost/m] price of a metre in the route guide's search, beside the costmap's own (on a
    flat costmap the route is the straight line). Read only with ``route_guide``."""
    route_weight: float = 1.0
    """[cost per step per m] price of distance from the route in the guide's tracking map."""
    route_iterations: int = 5
    """MPPI iterations on the tracking map, from the pure-pursuit drive along the route, before
    the solve's own ``iterations`` (0: the pursuit drive itself)."""
    temperature: float = 20.0
    """Fixed lambda (paper table: 20), used when ``target_ess`` is None."""
    target_ess: float | None = 0.05
    """If set, lambda is chosen per problem and iteration so the effective sample size
    1 / sum(w^2) reaches this fraction of K (bisection on log lambda). With a fixed lambda the
    weights often collapse onto one sample (REFERENCE_NOTES 1), which makes the IRL state
    visitation a single trajectory; 5% of K keeps about 100 of 2048 samples in play."""
    out_of_map_cost: float | None = None
    """Cost of a step outside the costmap. None: each problem's costmap maximum, so leaving the
    map is never cheaper than the worst cell on it (the authors use 0, which rewards leaving)."""
    model: BicycleConfig = field(default_factory=BicycleConfig)
    """Vehicle model and control limits."""
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    """Sampling noise."""
    dtype: Literal["float32", "float64"] = "float32"
    """Floating type of the solve; float64 for tests that compare backends."""

    def __post_init__(self) -> None:
        for name in ("num_samples", "horizon", "iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        _require_positive(self, "dt", "temperature")
        if not (math.isfinite(self.goal_weight) and self.goal_weight >= 0):
            raise ValueError(f"goal_weight must be finite and >= 0, got {self.goal_weight}")
        if not (
            isinstance(self.route_iterations, int)
            and not isinstance(self.route_iterations, bool)
            and self.route_iterations >= 0
        ):
            raise ValueError(
                f"route_iterations must be an integer >= 0, got {self.route_iterations!r}"
            )
        for name in ("goal_heading_weight", "length_weight", "route_length_cost", "route_weight"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("cost_per_metre", "route_guide"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.target_ess is not None and not 0.0 < self.target_ess <= 1.0:
            raise ValueError(
                f"target_ess must be None or a fraction of K in (0, 1], got {self.target_ess}"
            )
        if self.out_of_map_cost is not None and not math.isfinite(self.out_of_map_cost):
            raise ValueError(f"out_of_map_cost must be finite or None, got {self.out_of_map_cost}")
        for gain in ("k_v", "k_delta"):
            z = getattr(self.model, gain) * self.dt
            if z >= 2.0:
                raise ValueError(
                    f"model.{gain} * dt = {z:.3g} must be < 2 for the RK2 setpoint response to "
                    f"stay monotone (no overshoot past the target)"
                )
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {self.dtype!r}")

    @classmethod
    def irl(cls) -> MPPIConfig:
        """The inner solve of IRL and of Table I's evaluation (paper: K 2048, T 75, 10
        iterations, dt 0.1, kappa 20) with the route guide on (``route_guide``: on held-out
        seeds 41 + 43 headroom zero / oracle 1.77 against 1.21 without; README, Table I). The
        objective stays the paper's, cost per step: so a constant added to a costmap changes no
        plan (the ensembles' anchored levels rely on it; per metre it would be a length price)."""
        return cls(route_guide=True)

    @classmethod
    def mpc(cls) -> MPPIConfig:
        """On-board MPC (paper: K 512, T 60, 1 iteration, dt 0.15, v 1.5-3.5 m/s, kappa 10)."""
        return cls(
            num_samples=512,
            horizon=60,
            dt=0.15,
            iterations=1,
            goal_weight=10.0,
            model=BicycleConfig(v_min=1.5, v_max=3.5),
        )

    @classmethod
    def tiny(cls) -> MPPIConfig:
        """A small solve for tests: K 256, T 30, 3 iterations."""
        return cls(num_samples=256, horizon=30, iterations=3)

    def objective(self) -> tuple[float, float, float, float, float]:
        """The cost terms as the backends read them: (goal_weight, a, b, c, goal_heading_weight)
        with step t costing C[cell(x_t)] (a + b v_t) + c v_t (a = 1, b = 0 per step; a = 0,
        b = dt per metre; c = length_weight dt)."""
        a, b = (0.0, self.dt) if self.cost_per_metre else (1.0, 0.0)
        c = self.length_weight * self.dt
        return (self.goal_weight, a, b, c, self.goal_heading_weight)

    def with_(self, **changes: object) -> MPPIConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


def _require_positive(config: object, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
