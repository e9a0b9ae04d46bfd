"""Algorithm 1 on an analytic objective over a sphere (exploration.py)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import ExplorationConfig
from mjx_regrasp.controller import exploration
from mjx_regrasp.controller.params import params_of

R = 0.025


DT = 0.01


def _phi(c, u):
    """Smooth objective on the sphere, maximal at R u (range 0..10, like the normalised measures)."""
    return 5.0 * (1.0 + jnp.dot(c, u) / R)


def _explore_on_sphere(cfg, c0, u, key, cycles, phi_noise=0.0):
    p = params_of(cfg)

    def body(carry, k):
        s, c = carry
        normal = -c / jnp.linalg.norm(c)  # tip centre -> contact: into the object
        phi = _phi(c, u) + phi_noise * jax.random.normal(k)
        s, v = exploration.step(cfg, p, s, phi, c, normal)
        c = c + v * DT
        c = R * c / jnp.linalg.norm(c)  # the contact stays on the surface
        return (s, c), phi

    s0 = exploration.init(cfg, p, key, _phi(c0, u), c0)
    (s, c), phis = jax.lax.scan(body, (s0, c0), jax.random.split(key, cycles))
    return s, c, phis


SEEDS = 16


def _final_phis(estimator, seeds=SEEDS):
    cfg = dataclasses.replace(ExplorationConfig(), max_cycles=4000, estimator=estimator, epsilon=0.0)
    u = jnp.array([0.0, 0.0, 1.0])
    c0 = R * jnp.array([np.sin(1.0), 0.0, np.cos(1.0)])  # 1 rad (2.5 cm of surface) from the maximum
    run = jax.jit(jax.vmap(lambda k: _explore_on_sphere(cfg, c0, u, k, 4000)))
    s, c, phis = run(jax.random.split(jax.random.PRNGKey(0), seeds))
    return np.asarray(phis[:, 0]), np.asarray(phis[:, -1]), np.asarray(c), s


CLIMB_SEEDS = 64  # the rule's outcome depends on the random initial gradient: a distribution


def test_algorithm1_climbs_to_the_maximum_on_a_sphere():
    """The paper's per-axis rule from 64 random initial gradients, 1 rad from the maximum
    (phi 7.70 there, 10 at the maximum). Measured over two sets of 64 draws (jax 0.12.1):
    48-52 % reach the maximum (phi > 9.9), 72-75 % gain more than 1, mean final phi 9.35-9.39;
    the others stall where their path's directional derivative vanishes (the sliding average
    then decays to zero, which the stop test reads as convergence). The bounds below sit at
    least 2.4 standard errors under those figures."""
    start, final, c, s = _final_phis("per_axis", CLIMB_SEEDS)
    assert (final > 9.9).mean() > 0.35
    assert (final > start + 1.0).mean() > 0.6
    assert final.mean() > 9.0
    assert (np.asarray(s.updates) == 4000 // ExplorationConfig().update_every).all()


def test_min_norm_estimator_climbs_along_its_path():
    """(phi'-phi) dc/|dc|^2 sees only the directional derivative along the motion: it climbs,
    but turns towards the maximum less well than the per-axis rule."""
    start, final, _, _ = _final_phis("min_norm")
    assert (final > start + 0.1).all()
    assert np.median(final) > 8.5


def test_algorithm1_stops_at_epsilon_and_at_n_max():
    u = jnp.array([0.0, 0.0, 1.0])
    c0 = R * jnp.array([0.0, 0.0, 1.0])  # at the maximum: the tangential gradient vanishes
    cfg = dataclasses.replace(ExplorationConfig(), max_cycles=500, epsilon=5.0)
    s, _, _ = jax.jit(lambda k: _explore_on_sphere(cfg, c0, u, k, 600))(jax.random.PRNGKey(1))
    assert bool(s.done) and int(s.converged_at) < 500
    cfg = dataclasses.replace(ExplorationConfig(), max_cycles=50, epsilon=0.0)
    s, _, _ = _explore_on_sphere(cfg, c0 * 0 + R * jnp.array([1.0, 0, 0]), u, jax.random.PRNGKey(2), 80)
    assert bool(s.done) and int(s.converged_at) == 50


def test_initial_gradient_is_random_with_configured_sigma():
    cfg = ExplorationConfig()
    keys = jax.random.split(jax.random.PRNGKey(3), 3000)
    p = params_of(cfg)
    g = jax.vmap(lambda k: exploration.init(cfg, p, k, 0.0, jnp.zeros(3)).g)(keys)
    np.testing.assert_allclose(np.asarray(g).std(0), cfg.grad_init_std, rtol=0.06)


def test_raw_estimates_are_clipped_and_per_axis_is_the_papers():
    dc = jnp.array([0.001, 0.002, 0.0])
    est = exploration.estimate_gradient("per_axis", 0.1, dc)
    np.testing.assert_allclose(np.asarray(est), [100.0, 50.0, 0.0], rtol=1e-6)
    assert float(jnp.abs(exploration.estimate_gradient("per_axis", 0.1, jnp.zeros(3))).max()) == 0.0  # no division by 0
    cfg = ExplorationConfig(grad_max=10.0, smoothing=0.9)
    tx = exploration.gradient_filter(cfg, params_of(cfg))
    st = tx.init(jnp.zeros(3))
    out, _ = tx.update(jnp.array([300.0, 400.0, 0.0]), st)
    np.testing.assert_allclose(np.asarray(out), 0.1 * np.array([6.0, 8.0, 0.0]), rtol=1e-5)


def test_a_branch_change_restarts_the_finite_differences():
    """The hierarchy switching from phi_m (~5) to phi_s (~0.9) must not be differenced: the
    cycle of the change estimates nothing, phi, c and phi_start take the new branch's values,
    and the next estimate comes a full n cycles later, from the new branch's values alone."""
    cfg = ExplorationConfig()
    p = params_of(cfg)
    n = cfg.update_every
    c0 = jnp.array([0.0, 0.0, R])
    normal = jnp.array([0.0, 0.0, -1.0])
    s = exploration.init(cfg, p, jax.random.PRNGKey(0), 5.0, c0, 0)
    step = jax.jit(lambda s, phi, c, b: exploration.step(cfg, p, s, phi, c, normal, b))
    for i in range(1, n - 1):  # on branch 0, no update yet
        s, _ = step(s, 5.0 + 0.01 * i, c0 + jnp.array([1e-4 * i, 0.0, 0.0]), 0)
    g_before, updates_before = np.asarray(s.g), int(s.updates)
    c_switch = c0 + jnp.array([1e-4 * (n - 1), 0.0, 0.0])
    s, _ = step(s, 0.9, c_switch, 1)  # the branch changes
    assert int(s.restarts) == 1 and int(s.branch) == 1 and int(s.updates) == updates_before
    np.testing.assert_array_equal(np.asarray(s.g), g_before)
    assert float(s.phi) == pytest.approx(0.9) and float(s.phi_start) == pytest.approx(0.9)
    np.testing.assert_array_equal(np.asarray(s.c), np.asarray(c_switch))
    for i in range(1, n):  # n - 1 more cycles on branch 1: still no estimate
        s, _ = step(s, 0.9, c_switch + jnp.array([1e-4 * i, 0.0, 0.0]), 1)
        assert int(s.updates) == updates_before
    s, _ = step(s, 0.95, c_switch + jnp.array([1e-4 * n, 0.0, 0.0]), 1)
    assert int(s.updates) == updates_before + 1
    # the estimate is (0.95 - 0.9) / 1 mm = 50 /m along the slide (palm x), smoothed by lambda;
    # differenced across the change it would have been (0.95 - 5.09) / 1.9 mm, clipped to -100
    lam = cfg.smoothing
    np.testing.assert_allclose(np.asarray(s.g), lam * g_before + (1 - lam) * np.array([50.0, 0.0, 0.0]), rtol=1e-3)


def test_without_a_branch_change_nothing_restarts():
    cfg = ExplorationConfig()
    p = params_of(cfg)
    s = exploration.init(cfg, p, jax.random.PRNGKey(0), 5.0, jnp.zeros(3), 1)
    for _ in range(3 * cfg.update_every):
        s, _ = exploration.step(cfg, p, s, 5.0, jnp.zeros(3), jnp.array([0.0, 0.0, -1.0]), 1)
    assert int(s.restarts) == 0 and int(s.updates) == 3


def test_least_squares_recovers_a_planes_gradient_from_two_steps():
    """On phi = g . c (a plane), two steps in different directions determine g whole, where
    min_norm sees only its part along the last step and per_axis divides by the small axis."""
    g = np.array([30.0, -20.0, 0.0])
    r_cr = jnp.eye(3)
    steps = jnp.array([[1e-3, 2e-4, 0.0], [-3e-4, 1e-3, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    dphi = steps @ g
    est = exploration.least_squares_estimate(steps, dphi, jnp.array([True, True, False, False]), r_cr)
    np.testing.assert_allclose(np.asarray(est), g, rtol=1e-2)
    one = exploration.least_squares_estimate(steps, dphi, jnp.array([True, False, False, False]), r_cr)
    mn = exploration.min_norm_estimate(dphi[0], steps[0])
    np.testing.assert_allclose(np.asarray(one), np.asarray(mn), rtol=1e-2)  # one step: the min-norm answer
    assert float(jnp.abs(exploration.least_squares_estimate(steps, dphi, jnp.zeros(4, bool), r_cr)).max()) == 0.0


def test_least_squares_window_climbs_to_the_maximum_where_the_others_stall():
    """The window fit turns towards the maximum: from the 64 initial gradients of the per-axis
    test, 61 reach phi > 9.9 (per_axis 36, min_norm 9)."""
    start, final, _, s = _final_phis("least_squares", CLIMB_SEEDS)
    assert (final > 9.9).mean() > 0.85
    assert (final > start + 1.0).all()
    assert s.window_dc_m.shape == (CLIMB_SEEDS, ExplorationConfig().ls_window, 3)


def test_a_branch_change_empties_the_least_squares_window():
    cfg = dataclasses.replace(ExplorationConfig(), estimator="least_squares", update_every=1)
    p = params_of(cfg)
    normal = jnp.array([0.0, 0.0, -1.0])
    s = exploration.init(cfg, p, jax.random.PRNGKey(0), 5.0, jnp.array([0.0, 0.0, R]), 0)
    for i in range(1, 4):
        s, _ = exploration.step(cfg, p, s, 5.0 + 0.01 * i, jnp.array([1e-4 * i, 0.0, R]), normal, 0)
    assert int(s.window_valid.sum()) == 3
    s, _ = exploration.step(cfg, p, s, 0.9, jnp.array([4e-4, 0.0, R]), normal, 1)
    assert int(s.window_valid.sum()) == 0 and int(s.restarts) == 1
