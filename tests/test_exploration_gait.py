"""Algorithm 1 on an analytic objective over a sphere, and the gait's state sequence."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp import exploration, gait
from mjx_regrasp.config import ExplorationConfig, load_config

R = 0.025
DT = 0.01


def _phi(c, u):
    """Smooth objective on the sphere, maximal at R u (range 0..10, like the normalised measures)."""
    return 5.0 * (1.0 + jnp.dot(c, u) / R)


def _explore_on_sphere(cfg, c0, u, key, cycles, phi_noise=0.0):
    def body(carry, k):
        s, c = carry
        normal = -c / jnp.linalg.norm(c)  # tip centre -> contact: into the object
        phi = _phi(c, u) + phi_noise * jax.random.normal(k)
        s, v = exploration.step(cfg, s, phi, c, normal)
        c = c + v * DT
        c = R * c / jnp.linalg.norm(c)  # the contact stays on the surface
        return (s, c), phi

    s0 = exploration.init(cfg, key, _phi(c0, u), c0)
    (s, c), phis = jax.lax.scan(body, (s0, c0), jax.random.split(key, cycles))
    return s, c, phis


SEEDS = 16


def _final_phis(estimator):
    cfg = dataclasses.replace(ExplorationConfig(), max_cycles=4000, estimator=estimator, epsilon=0.0)
    u = jnp.array([0.0, 0.0, 1.0])
    c0 = R * jnp.array([np.sin(1.0), 0.0, np.cos(1.0)])  # 1 rad (2.5 cm of surface) from the maximum
    run = jax.jit(jax.vmap(lambda k: _explore_on_sphere(cfg, c0, u, k, 4000)))
    s, c, phis = run(jax.random.split(jax.random.PRNGKey(0), SEEDS))
    return np.asarray(phis[:, 0]), np.asarray(phis[:, -1]), np.asarray(c), s


def test_algorithm1_climbs_to_the_maximum_on_a_sphere():
    """The paper's per-axis rule from 16 random initial gradients: most runs end at the
    maximum (phi = 10); a run can stall where its path's directional derivative vanishes
    (the sliding average then decays to zero, which the stop test reads as convergence)."""
    start, final, c, s = _final_phis("per_axis")
    assert np.median(final) > 9.5
    assert (final > start + 1.0).sum() >= 12
    angles = np.arccos(np.clip(c @ np.array([0, 0, 1.0]) / R, -1, 1))
    assert np.median(angles) < 0.15
    assert (np.asarray(s.updates) == 4000 // ExplorationConfig().update_every).all()


def test_least_squares_estimator_climbs_along_its_path():
    """(phi'-phi) dc/|dc|^2 sees only the directional derivative along the motion: it climbs,
    but turns towards the maximum less well than the per-axis rule."""
    start, final, _, _ = _final_phis("least_squares")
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
    g = jax.vmap(lambda k: exploration.init(cfg, k, 0.0, jnp.zeros(3)).g)(keys)
    np.testing.assert_allclose(np.asarray(g).std(0), cfg.grad_init_std, rtol=0.06)


def test_raw_estimates_are_clipped_and_per_axis_is_the_papers():
    dc = jnp.array([0.001, 0.002, 0.0])
    est = exploration.estimate_gradient(0, 0.1, dc)
    np.testing.assert_allclose(np.asarray(est), [100.0, 50.0, 0.0], rtol=1e-6)
    assert float(jnp.abs(exploration.estimate_gradient(0, 0.1, jnp.zeros(3))).max()) == 0.0  # no division by 0
    tx = exploration.gradient_filter(ExplorationConfig(grad_max=10.0, smoothing=0.9))
    st = tx.init(jnp.zeros(3))
    out, _ = tx.update(jnp.array([300.0, 400.0, 0.0]), st)
    np.testing.assert_allclose(np.asarray(out), 0.1 * np.array([6.0, 8.0, 0.0]), rtol=1e-5)


def test_gait_visits_r_m_f_t_with_s_none_between():
    cfg = load_config(overrides=["gait.cycles=2"])
    s = gait.schedule(cfg)
    ph = jax.vmap(lambda t: gait.at(s, t))(jnp.arange(s.total))
    phase, active = np.asarray(ph.phase), np.asarray(ph.active)
    assert (phase[: s.fixed] == gait.FIXED).all() and (phase[s.fixed : s.fixed + s.settle] == gait.SETTLE).all()
    assert (active[: s.fixed + s.settle] == gait.NONE).all()
    seq = [int(a) for i, a in enumerate(active) if a != gait.NONE and (i == 0 or active[i - 1] != a)]
    assert seq == [3, 2, 1, 0] * 2  # R, M, F, T (FINGERS = th, ff, mf, rf)
    assert gait.state_names(s) == ["S_R", "S_M", "S_F", "S_T"] * 2
    # each visit: relax -> move -> explore -> regrip, in that order and length
    v0 = phase[s.fixed + s.settle : s.fixed + s.settle + s.visit_len]
    runs = [int(p) for i, p in enumerate(v0) if i == 0 or v0[i - 1] != p]
    assert runs == [gait.RELAX, gait.MOVE, gait.EXPLORE, gait.REGRIP]
    # the object turns one step per visit, only while moving
    rot = np.asarray(ph.rotation_rad)
    assert rot[-1] == pytest.approx(8 * cfg.gait.rotation_step_rad)
    assert np.all(np.diff(rot) >= -1e-7)
    assert np.all(np.diff(rot)[phase[1:] != gait.MOVE] == pytest.approx(0.0, abs=1e-7))
    # the force blend: four-finger plan in S_none, three-finger plan while moving and exploring
    blend = np.asarray(ph.blend)
    assert (blend[(phase == gait.MOVE) | (phase == gait.EXPLORE)] == 0).all()
    assert (blend[phase == gait.SETTLE] == 1).all()
    # the next explorer defines the next passive set: R -> M -> F -> T -> R
    nxt = np.asarray(ph.next_active)[phase == gait.EXPLORE]
    act = active[phase == gait.EXPLORE]
    assert all(int(n) == [3, 2, 1, 0][([3, 2, 1, 0].index(int(a)) + 1) % 4] for a, n in zip(act, nxt))


def test_return_step_lifts_travels_to_the_lead_direction_and_is_speed_limited(scene):
    """gait.reposition (beyond the paper): the relaxed fingertip's path in RETURN, per cycle."""
    from mjx_regrasp.controller import RETURN_HOVER_M, Controller

    cfg = load_config(overrides=["gait.reposition=true"])
    ctl = Controller(cfg, scene.kin)
    g, sch = cfg.gait, ctl.schedule
    vmax_m = g.reposition_speed_m_s * cfg.sim.control_dt_s
    obj, quat = jnp.array([0.01, -0.04, 0.12]), jnp.array([1.0, 0.0, 0.0, 0.0])  # object x = palm x
    home_dir = jnp.tile(jnp.array([0.0, 0.0, 1.0]), (4, 1))
    home_dist = jnp.full(4, 0.03)
    th = g.rotation_step_rad
    lead_dir = jnp.array([0.0, np.sin(th), np.cos(th)])  # z turned by -step about x

    def phase(tau):
        return gait.GaitPhase(*(jnp.asarray(v) for v in (gait.RETURN, 0, 3, 0, tau, 0.0, 0.0)))

    # mid-way, far from home: full speed, straight towards the lead direction plus the clearance
    far = obj + jnp.array([0.03, 0.0, 0.0])
    dx = ctl._return_step(phase(sch.ret // 2), jnp.tile(far, (4, 1)), obj, quat, home_dir, home_dist)
    assert float(jnp.linalg.norm(dx[0])) == pytest.approx(vmax_m, rel=1e-5)
    target = obj + lead_dir * (0.03 + g.reposition_clearance_m + RETURN_HOVER_M)
    np.testing.assert_allclose(dx[0] / vmax_m, (target - far) / jnp.linalg.norm(target - far), atol=1e-6)
    # on the lead direction mid-way, the tip is held off the surface: it moves outwards
    on_lead = jnp.tile(obj + lead_dir * 0.03, (4, 1))
    up = ctl._return_step(phase(sch.ret // 2), on_lead, obj, quat, home_dir, home_dist)
    assert float(up[0] @ lead_dir) > 0.9 * vmax_m
    # in the last cycle it comes down to just above the surface (the touch is the force loop's)
    high = on_lead + lead_dir * g.reposition_clearance_m
    down = ctl._return_step(phase(sch.ret - 1), high, obj, quat, home_dir, home_dist)
    assert float(down[0] @ lead_dir) < 0


def test_gait_with_reposition_inserts_return_after_move():
    cfg = load_config(overrides=["gait.reposition=true", "gait.cycles=1"])
    s = gait.schedule(cfg)
    assert s.ret == cfg.gait.return_cycles and s.visit_len == (cfg.gait.relax_cycles + s.ret + cfg.gait.move_cycles
                                                              + cfg.explore.max_cycles + cfg.gait.regrip_cycles)
    t = np.arange(s.fixed + s.settle, s.fixed + s.settle + s.visit_len)
    ph = jax.vmap(lambda x: gait.at(s, x))(jnp.asarray(t))
    phase = np.asarray(ph.phase)
    runs = [int(p) for i, p in enumerate(phase) if i == 0 or p != phase[i - 1]]
    assert runs == [gait.RELAX, gait.MOVE, gait.RETURN, gait.EXPLORE, gait.REGRIP]
    # the step is complete and held while the finger returns, on the three-finger plan
    rot = np.asarray(ph.rotation_rad)[phase == gait.RETURN]
    np.testing.assert_allclose(rot, cfg.gait.rotation_step_rad, rtol=1e-6)
    assert (np.asarray(ph.blend)[phase == gait.RETURN] == 0).all()
    assert gait.schedule(load_config()).ret == 0  # the paper's gait has no RETURN
