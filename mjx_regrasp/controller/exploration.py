"""Algorithm 1: explore the unknown surface with the active fingertip, following an
online estimate of the objective's gradient (paper, section IV-B; DESIGN.md restated).

    g_r ~ N(0, sigma0)                          random initial gradient, palm frame
    every n cycles:  dc_c = P R_r^c (c' - c)    contact displacement in the tangent plane
                     grad_c = [(phi'-phi)/dc_x, (phi'-phi)/dc_y, 0]   (per-axis, paper)
                     clip |grad_c| to grad_max; g_r <- lam g_r + (1 - lam) R_c^r grad_c
    c_dot_r = eta R_c^r P R_r^c g_r             until |P R_r^c g_r| < eps or i > N_max

The update of g is an optimiser step: norm clipping, then a sliding average with a random
(not zero) initial value. It is written as an optax GradientTransformation, so the
paper's rule ("paper") and others ("momentum", "adam") are chosen by configuration, and
so is the estimator of the raw gradient from the path's finite differences:
  "per_axis" (the paper): dphi / dc per tangent axis; it divides by whichever component of
      the step is small, so a step along one axis gives a large estimate on the other;
  "min_norm": the smallest gradient consistent with the last step, dphi dc / |dc|^2; it
      sees only the directional derivative along the path, so it climbs but cannot turn
      towards the maximum on its own;
  "least_squares": the tangent gradient fitted to the last `ls_window` steps (ridge, in
      the present tangent plane): two steps in different directions determine it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_regrasp.config import ExplorationConfig
from mjx_regrasp.controller.params import ExploreParams
from mjx_regrasp.controller.spatial import clip_norm

ESTIMATORS = ("per_axis", "least_squares", "min_norm")
MIN_DISPLACEMENT_M = 1e-6  # below this an axis' finite difference is undefined: left out
# least_squares: the ridge, relative to the window's mean squared step per tangent axis. Small
# enough that two independent steps give their exact plane (0.5 % shrink), large enough that one
# step alone gives the min_norm estimate instead of an unbounded one along the unseen axis
LS_RIDGE = 1e-2


class SlidingAverageState(NamedTuple):
    average: jax.Array


def sliding_average(decay: float) -> optax.GradientTransformation:
    """EMA whose initial value is the params passed to init (the random initial gradient)."""

    def init_fn(initial):
        return SlidingAverageState(average=jnp.asarray(initial))

    def update_fn(updates, state, params=None):
        del params
        avg = decay * state.average + (1.0 - decay) * updates
        return avg, SlidingAverageState(average=avg)

    return optax.GradientTransformation(init_fn, update_fn)


def gradient_filter(cfg: ExplorationConfig, p: ExploreParams) -> optax.GradientTransformation:
    """raw estimate -> smoothed gradient (units 1/m); eta is applied by the caller. `cfg`
    gives the structure (filter), `p` the traced numbers."""
    clip = optax.clip_by_global_norm(p.grad_max)
    if cfg.filter == "paper":
        return optax.chain(clip, sliding_average(p.smoothing))
    if cfg.filter == "momentum":
        return optax.chain(clip, optax.trace(decay=p.smoothing, nesterov=True))
    # adam: normalised steps, scaled back to the clip norm so eta keeps its meaning
    return optax.chain(clip, optax.scale_by_adam(b1=p.smoothing), optax.scale(p.grad_max))


def contact_frame(normal: jax.Array) -> jax.Array:
    """R_c^r (3, 3): columns x, y tangent and z = normal, with x in the plane of palm x."""
    n = normal / jnp.maximum(jnp.linalg.norm(normal), 1e-9)
    ref = jnp.where(jnp.abs(n[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    x = ref - jnp.dot(ref, n) * n
    x = x / jnp.linalg.norm(x)
    return jnp.stack([x, jnp.cross(n, x), n], axis=-1)


P_TANGENT = np.diag([1.0, 1.0, 0.0])  # numpy: no device work at import (jax.distributed comes first)


class ExploreState(NamedTuple):
    i: jax.Array  # cycle count
    g: jax.Array  # (3,) smoothed gradient, palm frame (1/m)
    opt_state: optax.OptState
    phi: jax.Array  # objective at the last update
    c: jax.Array  # (3,) contact at the last update, palm frame
    phi_start: jax.Array
    done: jax.Array  # bool
    converged_at: jax.Array  # cycles when the stop test first held (max_cycles if never)
    updates: jax.Array  # number of gradient re-estimates
    branch: jax.Array  # () int: which objective phi is (0 phi_m, 1 phi_s: the hierarchy's branch)
    since: jax.Array  # cycles since the last re-estimate or restart
    restarts: jax.Array  # number of branch changes
    window_dc_m: jax.Array  # (W, 3) the last W update steps, palm frame, newest first (least_squares; else W = 1)
    window_dphi: jax.Array  # (W,) their changes of phi
    window_valid: jax.Array  # (W,) bool: a step on the present branch, long enough to difference


def window_size(cfg: ExplorationConfig) -> int:
    return cfg.ls_window if cfg.estimator == "least_squares" else 1


def init(cfg: ExplorationConfig, p: ExploreParams, key: jax.Array, phi0, c0, branch0=0) -> ExploreState:
    g0 = p.grad_init_std * jax.random.normal(key, (3,))
    tx = gradient_filter(cfg, p)
    opt_state = tx.init(g0)
    w = window_size(cfg)
    return ExploreState(
        i=jnp.asarray(0), g=g0, opt_state=opt_state, phi=jnp.asarray(phi0), c=jnp.asarray(c0),
        phi_start=jnp.asarray(phi0), done=jnp.asarray(False), converged_at=jnp.asarray(cfg.max_cycles),
        updates=jnp.asarray(0), branch=jnp.asarray(branch0, jnp.int32), since=jnp.asarray(0),
        restarts=jnp.asarray(0), window_dc_m=jnp.zeros((w, 3)), window_dphi=jnp.zeros(w),
        window_valid=jnp.zeros(w, bool),
    )


def per_axis_estimate(dphi, dc_c: jax.Array) -> jax.Array:
    """The paper's rule: dphi / dc per tangent axis of the contact frame (an axis whose step
    is below MIN_DISPLACEMENT_M is left out)."""
    safe = jnp.abs(dc_c[:2]) > MIN_DISPLACEMENT_M
    per_axis = jnp.where(safe, dphi / jnp.where(safe, dc_c[:2], 1.0), 0.0)
    return jnp.concatenate([per_axis, jnp.zeros(1)])


def min_norm_estimate(dphi, dc_c: jax.Array) -> jax.Array:
    """The least-norm g with g . dc = dphi in the tangent plane: dphi dc / |dc|^2."""
    n2 = jnp.dot(dc_c[:2], dc_c[:2])
    g = jnp.where(n2 > MIN_DISPLACEMENT_M**2, dphi * dc_c / jnp.maximum(n2, 1e-18), 0.0)
    return g * jnp.array([1.0, 1.0, 0.0])


def least_squares_estimate(window_dc_m, window_dphi, window_valid, r_cr) -> jax.Array:
    """The tangent gradient (contact frame) that fits g . dc_k = dphi_k over the window's valid
    steps, each expressed in the present tangent plane (ridge LS_RIDGE: see there)."""
    a = (window_dc_m @ r_cr[:, :2]) * window_valid[:, None]  # (W, 2)
    b = window_dphi * window_valid
    ata = a.T @ a
    ridge = LS_RIDGE * jnp.trace(ata) / 2.0 + 1e-18
    g2 = jnp.linalg.solve(ata + ridge * jnp.eye(2), a.T @ b)
    return jnp.concatenate([g2, jnp.zeros(1)])


def estimate_gradient(estimator: str, dphi, dc_c: jax.Array, window=None, r_cr=None) -> jax.Array:
    """Raw gradient in the contact frame from the last step dc_c (tangent components) or, for
    least_squares, from the window of steps (window_dc_m, window_dphi, window_valid)."""
    if estimator == "per_axis":
        return per_axis_estimate(dphi, dc_c)
    if estimator == "min_norm":
        return min_norm_estimate(dphi, dc_c)
    return least_squares_estimate(*window, r_cr)


def step(cfg: ExplorationConfig, p: ExploreParams, s: ExploreState, phi_now, c_now,
         normal, branch_now=0) -> tuple[ExploreState, jax.Array]:
    """One control cycle; returns the new state and the commanded contact velocity (m/s).

    `branch_now` says which function phi_now is a value of (the hierarchical objective's
    branch). When it changes, a difference phi_now - phi would subtract two different
    functions, so Algorithm 1 restarts its finite differences there: phi, c and phi_start
    take this cycle's values, no gradient is estimated this cycle and the next one comes
    n cycles later. The smoothed gradient g (the search direction) is kept."""
    tx = gradient_filter(cfg, p)
    i = s.i + 1
    branch_now = jnp.asarray(branch_now, jnp.int32)
    restart = branch_now != s.branch
    since = s.since + 1
    r_cr = contact_frame(normal)  # contact -> palm
    do_update = (since >= p.update_every) & ~s.done & ~restart
    dc_c = P_TANGENT @ (r_cr.T @ (c_now - s.c))
    dphi = phi_now - s.phi
    # least_squares: the window with this step in front (kept where it updates), emptied on a
    # restart; the other estimators carry it unchanged
    window = (s.window_dc_m, s.window_dphi, s.window_valid & ~restart)
    if cfg.estimator == "least_squares":
        pushed = (jnp.concatenate([(c_now - s.c)[None], s.window_dc_m[:-1]]),
                  jnp.concatenate([jnp.reshape(dphi, (1,)), s.window_dphi[:-1]]),
                  jnp.concatenate([(jnp.linalg.norm(dc_c) > MIN_DISPLACEMENT_M)[None], s.window_valid[:-1]]))
        window = tuple(jnp.where(do_update, a, b) for a, b in zip(pushed, window))
        raw_c = estimate_gradient(cfg.estimator, dphi, dc_c, pushed, r_cr)
    else:
        raw_c = estimate_gradient(cfg.estimator, dphi, dc_c)
    raw_c = jnp.where(jnp.all(jnp.isfinite(raw_c)), raw_c, 0.0)
    g_new, opt_new = tx.update(r_cr @ raw_c, s.opt_state)
    g = jnp.where(do_update, g_new, s.g)
    opt_state = jax.tree.map(lambda a, b: jnp.where(do_update, a, b), opt_new, s.opt_state)
    phi = jnp.where(do_update | restart, phi_now, s.phi)
    c = jnp.where(do_update | restart, c_now, s.c)
    g_tangent = r_cr @ (P_TANGENT @ (r_cr.T @ g))
    stop = (jnp.linalg.norm(g_tangent) < p.epsilon) | (i > cfg.max_cycles)
    newly = stop & ~s.done
    converged_at = jnp.where(newly, jnp.minimum(i, cfg.max_cycles), s.converged_at)
    done = s.done | stop
    velocity = jnp.where(done, 0.0, p.eta) * g_tangent
    velocity = clip_norm(velocity, p.max_speed_m_s)
    s = ExploreState(i=i, g=g, opt_state=opt_state, phi=phi, c=c,
                     phi_start=jnp.where(restart, phi_now, s.phi_start), done=done,
                     converged_at=converged_at, updates=s.updates + do_update.astype(jnp.int32),
                     branch=branch_now, since=jnp.where(do_update | restart, 0, since),
                     restarts=s.restarts + restart.astype(jnp.int32),
                     window_dc_m=window[0], window_dphi=window[1], window_valid=window[2])
    return s, velocity
