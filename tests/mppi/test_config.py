"""The presets carry the paper's appendix tables."""

from riskmap.mppi import MPPIConfig


def test_irl_preset_matches_the_paper() -> None:
    c = MPPIConfig.irl()
    assert (c.num_samples, c.horizon, c.iterations, c.dt, c.goal_weight) == (
        2048,
        75,
        10,
        0.1,
        20.0,
    )
    assert (c.model.v_min, c.model.v_max) == (2.0, 15.0)
    assert (c.model.wheelbase, c.model.k_v, c.model.k_delta) == (3.0, 1.0, 10.0)
    assert (c.noise.sigma, c.noise.alpha, c.noise.ou_scale, c.noise.d_ou_scale) == (
        (1.0, 0.1),
        0.9,
        10.0,
        5.0,
    )
    assert c.temperature == 20.0


def test_mpc_preset_matches_the_paper() -> None:
    c = MPPIConfig.mpc()
    assert (c.num_samples, c.horizon, c.iterations, c.dt, c.goal_weight) == (512, 60, 1, 0.15, 10.0)
    assert (c.model.v_min, c.model.v_max) == (1.5, 3.5)
