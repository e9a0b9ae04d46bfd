"""Object-state estimation: what the controller believes the object's pose is, fused from
the hand's own sensing and the (noisy, biased, slow, late) vision pose.

An error-state Kalman filter on the pose x = (p, R) in the palm frame, per-axis creep
factors k (3,) and drift rates v_p (3,), v_theta (3,) (the object's slip on the grasp per
cycle); error state delta = (dp, dtheta, dk, dv_p, dv_theta, dp_ref, dtheta_ref) (21,),
dtheta a palm-frame rotation vector (R_true = exp(dtheta) R_est):

  prediction (every cycle): the object's motion (R_o = exp(w), t_o) that the passive fingers
      gave it between the last cycle and this one (`odometry`):
      "rolling" (default): the fingertips roll on the object without slip, so at each
      contact c_i (FK + the filtered tactile direction, last cycle) the object's material
      point moves as the fingertip's: dp + w x (c_i - p) = dc_i + w_i x (c_i - centre_i),
      with dc_i, w_i the tip's displacement and rotation by FK of the measured joints; a
      least-squares fit over the contacts (3 equations each), p <- p + dp;
      "tips": the fingertip centres' rigid motion, a weighted Kabsch fit,
      p <- exp((1 + k) * w) (p - c_prev) + c_now; it reads R / (R + r) of a sphere's turn
      when the tips (radius r) do not turn themselves (0.71 for the default grasp; the
      creep factors below absorb it); "contacts": the same fit of the contact points (their
      3 mm tactile noise moves the fit); "none", a constant pose. Each palm axis of the
      rotation is scaled by (1 + k_i) and the drift added: R <- exp((1 + k) * w + v_theta) R,
      p <- p + ... + v_p.
      Only fingers reported in contact in both cycles take part, at least three (else the
      pose is held), and none while the fixture holds the object. P <- F P F^T + Q,
      F = I + diag(w) in the (dtheta, dk) block and I in the (dp, dv_p) and (dtheta,
      dv_theta) blocks, Q = diag(odom_pos_std^2 I3, odom_rot_std^2 I3,
      odom_scale_walk_std^2 I3, drift_pos_walk_std^2 I3, drift_rot_walk_std^2 I3, 0): the
      per-cycle error of that model (uneven creep, FK noise), white by assumption.
      Why k: the fingertips roll and creep on the object, so the grasp's rigid motion is not
      the object's. Measured on the default grasp (one visit, per cycle, log_every=1): the
      fingertip centres' rotation about the turning axis (palm y) is 0.79 of the object's
      (correlation 0.98), and they add a spurious turn about palm z (-0.009 rad over a
      0.086 rad MOVE) as the force loop reshapes the triangle of tips. Both are steady
      within a visit, so they are states, observed by the vision corrections whenever the
      grasp turns; without them the estimate trails vision by the unseen part of every turn
      divided by the Kalman gain (0.0095 rad at the defaults with exact vision). The rolling
      model reads the turn whole (per cycle against the true object, 4 episodes: 1.006 of
      it in MOVE, against 0.77 for "tips"), so k is left with the residual: MuJoCo's soft
      friction lets the object slip on the tips under its weight (0.2-0.3 mm/s,
      tools/hold_creep.py), which no odometry of the hand can see: the residual
      accumulates as a drift (7e-3 rad per axis over 100 cycles, where a white residual of
      the same size would give 1.2e-3; tools/odometry_check.py), 10 times less with
      MuJoCo's friction stiffened (sim.impratio = 100). Hence the drift rates, a slowly
      wandering slip per cycle that vision observes (docs/results.md: at impratio 10, case
      a's worst position error 1.1 -> 0.6 mm with them). They are off by default: the
      default friction is the stiff one (impratio 100), where they only add noise; so are
      the creep factors (odom_scale_std and odom_scale_walk_std 0: k stays 0), since with
      the rolling model and that friction k has nothing to learn, and a k set by the first
      MOVE's noisy frames was case a's largest error (63/64 within both bounds without it,
      53/64 with it; docs/results.md).
  correction (when a vision frame is delivered): the frame shows the pose L cycles ago
      (L = estimator.vision_latency_cycles, the latency the filter assumes, traced), so its
      innovation is taken against the estimate of that cycle, kept in a history, and the
      correction is applied to the present estimate and to the history alike (the motion
      since is the odometry's, which the correction does not change).
      nu = (z_p - p_{t-L}, log(z_R R_{t-L}^T)), S = H P H^T + V, K = P H^T S^-1,
      delta = K nu, P <- (I - K H) P (I - K H)^T + K V K^T (Joseph form),
      V = diag(vision_pos_std^2 I3, vision_rot_std^2 I3). A frame with
      nu^T S^-1 nu > gate_sigma^2 is dropped (gate_sigma > 0).

While the fixture holds the object (the gait's first phase: the object is known to be
still) the filter calibrates instead: the estimate is the mean of the frames so far, the
vision's noise variance is their scatter (pooled over the three axes of position and of
rotation; `learn_vision_noise`, floored at vision_*_std_min), and the covariance is that
variance over the number of frames. From release on the Kalman filter runs with that
measured vision noise, so the same defaults serve exact vision (the gain goes to about one,
the controller sees the frames nearly as they are) and 1 mm / 0.01 rad frames (a gain of a
few percent); a constant bias does not scatter and is not seen.

The pose at release (the controller's "rotate in place" reference) is a clone in the
filter (stochastic cloning): while the fixture holds the object the clone is the present
estimate, with the same covariance; from release on it is kept with its cross-covariance
to the present pose, so every later vision correction also corrects the reference by as
much of it as the two still share. Frozen at release instead, the reference would keep the
error of the first frames' average (0.01 rad / sqrt(30) per axis) for good.

Why this model: the hand measures its own motion precisely (encoders) but not the object's
(the contacts creep), vision measures the object without drift but noisily: the Kalman gain
K ~ odom_std / vision_std per axis weighs the two. A constant vision bias is not observable
from these inputs (both sources agree on motion, not on absolute pose): it passes into the
estimate, and the controller then turns the object about a biased frame; the metrics
measure that against the truth (episode.py).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_regrasp.config import MAX_VISION_LATENCY_CYCLES, EstimatorConfig
from mjx_regrasp.controller.observation import Observation
from mjx_regrasp.controller.params import EstimatorParams
from mjx_regrasp.controller.spatial import (
    quat_conj,
    quat_from_mat,
    quat_from_rotvec,
    quat_mul,
    quat_to_mat,
    quat_to_rotvec,
    skew,
    unit,
)

ODOMETRY = ("contacts", "tips", "rolling", "none")
MIN_ODOMETRY_POINTS = 3  # a rigid motion in 3-D needs three non-collinear points
# the error state's blocks
P_, TH, K_, VP, VTH, P_REF, TH_REF = (slice(i, i + 3) for i in range(0, 21, 3))
N_ERR = 21
N_NOW = 15  # p, theta, k, the drift rates: the part that moves (the clone is a copy of its first 6)
# |k| limit: the object turns between 0.5 and 1.5 times the grasp on each axis. Unbounded,
# k fitted a spurious turn of the tips (k_z -> -1.4 in a noisy episode: the prediction then
# turned against the tips, the controller chased it, and the error oscillated to 0.03 rad)
MAX_CREEP = 0.5
ROLLING_LENGTH_M = 0.03  # the rolling fit's scale between metres and radians (a grasp's size)
MIN_CALIBRATION_FRAMES = 3  # fewer held frames: the configured vision std's are used


class OdometryInput(NamedTuple):
    """What the hand senses of its passive fingers in one cycle (all from the measured joints
    and the filtered tactile directions)."""

    centres_m: jax.Array  # (4, 3) fingertip sphere centres (FK), palm frame
    rot: jax.Array  # (4, 3, 3) distal body orientations (FK), palm frame
    contact_m: jax.Array  # (4, 3) estimated contact points (FK + filtered tactile direction)
    valid: jax.Array  # (4,) bool: passive and reported in contact


class EstimatorState(NamedTuple):
    pos_m: jax.Array  # (3,) palm frame
    quat: jax.Array  # (4,) w x y z, object -> palm
    odom_scale: jax.Array  # (3,) k: per palm axis, the object turns (1 + k) times the grasp
    drift_pos_m: jax.Array  # (3,) the object's slip on the grasp per cycle (m), palm frame
    drift_rot_rad: jax.Array  # (3,) its turn on the grasp per cycle (rad), palm frame
    ref_pos_m: jax.Array  # (3,) the pose at release (the present pose until then)
    ref_quat: jax.Array  # (4,)
    cov: jax.Array  # (21, 21) error-state covariance (m^2, rad^2, 1, m^2, rad^2, m^2, rad^2)
    prev_points_m: jax.Array  # (4, 3) the odometry points of the last cycle
    prev_valid: jax.Array  # (4,) bool
    prev_rot: jax.Array  # (4, 3, 3) the distal orientations of the last cycle (rolling odometry)
    prev_contact_m: jax.Array  # (4, 3) the contact estimates of the last cycle (rolling odometry)
    hist_pos_m: jax.Array  # (MAX_VISION_LATENCY_CYCLES + 1, 3) estimates of the last cycles, newest first
    hist_quat: jax.Array  # (MAX_VISION_LATENCY_CYCLES + 1, 4)
    odom_rotvec_rad: jax.Array  # (3,) the grasp's rotation in the last cycle (palm frame, before k)
    frames_used: jax.Array  # () int: vision frames fused
    frames_gated: jax.Array  # () int: vision frames dropped by the gate
    anchor_pos_m: jax.Array  # (3,) the first frame (calibration: frames are taken relative to it)
    anchor_quat: jax.Array  # (4,)
    frame_mean: jax.Array  # (6,) mean of the held frames relative to the anchor (m, rad)
    frame_m2: jax.Array  # (6,) their sum of squared deviations (Welford)
    frame_n: jax.Array  # () frames seen while held
    vision_var: jax.Array  # (2,) the vision's noise variance per axis: position (m^2), rotation (rad^2)


def init(obs: Observation, p: EstimatorParams) -> EstimatorState:
    """Start at the first vision frame, with the vision's own uncertainty."""
    n = MAX_VISION_LATENCY_CYCLES + 1
    cov = jnp.diag(jnp.concatenate([jnp.full(3, p.vision_pos_std_m**2), jnp.full(3, p.vision_rot_std_rad**2),
                                    _moving_prior(p)]))
    return EstimatorState(pos_m=obs.object_pos_m, quat=obs.object_quat, odom_scale=jnp.zeros(3),
                          drift_pos_m=jnp.zeros(3), drift_rot_rad=jnp.zeros(3),
                          ref_pos_m=obs.object_pos_m, ref_quat=obs.object_quat, cov=_clone(cov),
                          prev_points_m=jnp.zeros((4, 3)), prev_valid=jnp.zeros(4, bool),
                          prev_rot=jnp.tile(jnp.eye(3), (4, 1, 1)), prev_contact_m=jnp.zeros((4, 3)),
                          hist_pos_m=jnp.tile(obs.object_pos_m, (n, 1)), hist_quat=jnp.tile(obs.object_quat, (n, 1)),
                          odom_rotvec_rad=jnp.zeros(3), frames_used=jnp.asarray(0), frames_gated=jnp.asarray(0),
                          anchor_pos_m=obs.object_pos_m, anchor_quat=obs.object_quat, frame_mean=jnp.zeros(6),
                          frame_m2=jnp.zeros(6), frame_n=jnp.asarray(0),
                          vision_var=jnp.stack([p.vision_pos_std_m**2, p.vision_rot_std_rad**2]))


def kabsch(a: jax.Array, b: jax.Array, w: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Weighted rigid motion b ~ R (a - ca) + cb: (R (3, 3), ca, cb). Weights w (n,) >= 0."""
    ws = jnp.maximum(w.sum(), 1e-12)
    ca = (w[:, None] * a).sum(0) / ws
    cb = (w[:, None] * b).sum(0) / ws
    h = jnp.einsum("n,ni,nj->ij", w, a - ca, b - cb)
    u, _, vt = jnp.linalg.svd(h)
    d = jnp.sign(jnp.linalg.det(vt.T @ u.T))
    d = jnp.where(d == 0, 1.0, d)
    r = vt.T @ jnp.diag(jnp.stack([1.0, 1.0, d])) @ u.T
    return r, ca, cb


def rolling_motion(prev_centres, prev_rot, prev_contact, centres, rot, w, origin, length_m):
    """The object's small motion (translation of `origin` (3,), rotation vector (3,)) that
    rolls it, without slip, with fingertips that moved from (prev_centres, prev_rot) to
    (centres, rot), touching at prev_contact: at each contact the object's material point
    moves as the fingertip's, dp + dth x (c - origin) = dc_i + dth_i x (c - centre_i),
    solved by weighted least squares over the contacts (weights w (n,)). The rotation
    columns are scaled by `length_m` so that metres and radians weigh alike."""
    dc = centres - prev_centres
    dth_tip = jax.vmap(lambda a, b: quat_to_rotvec(quat_from_mat(b @ a.T)))(prev_rot, rot)
    b = dc + jnp.cross(dth_tip, prev_contact - prev_centres)  # (n, 3) the tip's material at the contact
    lever = skew((prev_contact - origin) / length_m)
    a = jnp.concatenate([jnp.broadcast_to(jnp.eye(3), lever.shape), -lever], axis=-1)  # (n, 3, 6)
    normal = jnp.einsum("n,nki,nkj->ij", w, a, a) + 1e-9 * jnp.eye(6)
    x = jnp.linalg.solve(normal, jnp.einsum("n,nki,nk->i", w, a, b))
    return x[:3], x[3:] / length_m


def predict(cfg: EstimatorConfig, p: EstimatorParams, s: EstimatorState, odo: OdometryInput) -> EstimatorState:
    """Carry the pose by the motion of the valid fingers since the last cycle ("tips",
    "contacts": the rigid motion of their points; "rolling": the object rolled by the
    fingertips), its rotation scaled by (1 + k), the drift rates added."""
    points = odo.contact_m if cfg.odometry == "contacts" else odo.centres_m
    both = odo.valid & s.prev_valid
    enough = both.sum() >= MIN_ODOMETRY_POINTS
    if cfg.odometry == "none":
        enough = jnp.asarray(False)
    wts = both.astype(points.dtype)
    if cfg.odometry == "rolling":
        dpos, w = rolling_motion(s.prev_points_m, s.prev_rot, s.prev_contact_m, odo.centres_m, odo.rot, wts,
                                 s.pos_m, ROLLING_LENGTH_M)
        enough = enough & jnp.all(jnp.isfinite(w)) & jnp.all(jnp.isfinite(dpos))
        w = jnp.where(enough, w, 0.0)
        moved = s.pos_m + dpos
    else:
        r, ca, cb = kabsch(s.prev_points_m, points, wts)
        enough = enough & jnp.all(jnp.isfinite(r))
        w = jnp.where(enough, quat_to_rotvec(quat_from_mat(jnp.where(enough, r, jnp.eye(3)))), 0.0)
        # the centres' motion carries the pose about their centroid (k stays within +-MAX_CREEP)
        moved = quat_to_mat(quat_from_rotvec((1.0 + s.odom_scale) * w)) @ (s.pos_m - ca) + cb
    # the grasp's rotation scaled by (1 + k), plus the slip rates while the grasp carries the object
    rq = quat_from_rotvec((1.0 + s.odom_scale) * w + jnp.where(enough, s.drift_rot_rad, 0.0))
    pos = jnp.where(enough, moved + s.drift_pos_m, s.pos_m)
    quat = unit(quat_mul(rq, s.quat))
    on = enough.astype(w.dtype)
    f = jnp.eye(N_ERR).at[TH, K_].set(jnp.diag(w)).at[P_, VP].set(on * jnp.eye(3)).at[TH, VTH].set(on * jnp.eye(3))
    q = jnp.concatenate([jnp.full(3, p.odom_pos_std_m**2), jnp.full(3, p.odom_rot_std_rad**2),
                         jnp.full(3, p.odom_scale_walk_std**2), jnp.full(3, p.drift_pos_walk_std_m**2),
                         jnp.full(3, p.drift_rot_walk_std_rad**2), jnp.zeros(6)])
    return s._replace(pos_m=pos, quat=quat, cov=f @ s.cov @ f.T + jnp.diag(q), prev_points_m=points,
                      prev_valid=odo.valid, prev_rot=odo.rot, prev_contact_m=odo.contact_m, odom_rotvec_rad=w)


def correct(p: EstimatorParams, s: EstimatorState, z_pos: jax.Array, z_quat: jax.Array,
            fresh: jax.Array) -> EstimatorState:
    """Fuse a delivered vision frame (it shows the pose of the history entry L cycles old)."""
    late = jnp.maximum(p.vision_latency_cycles, 0)  # -1 (the sensors' own) is resolved by the world
    nu = jnp.concatenate([z_pos - s.hist_pos_m[late], quat_to_rotvec(quat_mul(z_quat, quat_conj(s.hist_quat[late])))])
    v = jnp.diag(jnp.repeat(s.vision_var, 3))
    h = jnp.eye(6, N_ERR)  # vision sees the present pose
    sm = h @ s.cov @ h.T + v
    sm_inv = jnp.linalg.inv(sm)  # one 6x6 inverse for the gain and the gate
    k = s.cov @ h.T @ sm_inv
    m2 = nu @ sm_inv @ nu
    accept = fresh & ((p.gate_sigma <= 0) | (m2 <= p.gate_sigma**2))
    delta = jnp.where(accept, k @ nu, 0.0)
    ik = jnp.eye(N_ERR) - k @ h
    cov = jnp.where(accept, ik @ s.cov @ ik.T + k @ v @ k.T, s.cov)
    dq = quat_from_rotvec(delta[TH])
    shift_q = lambda q: unit(quat_mul(dq, q))  # noqa: E731
    k_new = jnp.clip(s.odom_scale + delta[K_], -MAX_CREEP, MAX_CREEP)
    return s._replace(pos_m=s.pos_m + delta[P_], quat=shift_q(s.quat), odom_scale=k_new,
                      drift_pos_m=s.drift_pos_m + delta[VP], drift_rot_rad=s.drift_rot_rad + delta[VTH],
                      ref_pos_m=s.ref_pos_m + delta[P_REF],
                      ref_quat=unit(quat_mul(quat_from_rotvec(delta[TH_REF]), s.ref_quat)), cov=cov,
                      hist_pos_m=s.hist_pos_m + delta[P_], hist_quat=jax.vmap(shift_q)(s.hist_quat),
                      frames_used=s.frames_used + accept.astype(jnp.int32),
                      frames_gated=s.frames_gated + (fresh & ~accept).astype(jnp.int32))


def _moving_prior(p: EstimatorParams) -> jax.Array:
    """The prior variances of k and the drift rates (9,)."""
    return jnp.concatenate([jnp.full(3, p.odom_scale_std**2), jnp.full(3, p.drift_pos_std_m**2),
                            jnp.full(3, p.drift_rot_std_rad**2)])


def _clone(cov: jax.Array) -> jax.Array:
    """The (21, 21) covariance with the reference a copy of the present pose (its blocks
    those of the pose's), from the covariance's present part (p, theta, k, v_p, v_theta)."""
    t = jnp.concatenate([jnp.eye(N_NOW), jnp.eye(6, N_NOW)])  # [now, p_ref, th_ref] <- now
    return t @ cov[:N_NOW, :N_NOW] @ t.T


def calibrate(cfg: EstimatorConfig, p: EstimatorParams, s: EstimatorState, obs: Observation) -> EstimatorState:
    """One cycle with the object held still: the estimate is the mean of the frames, the
    vision noise their scatter, the covariance that over the frame count."""
    r = jnp.concatenate([obs.object_pos_m - s.anchor_pos_m,
                         quat_to_rotvec(quat_mul(obs.object_quat, quat_conj(s.anchor_quat)))])
    fresh = obs.vision_fresh
    n = s.frame_n + fresh.astype(jnp.int32)
    d = r - s.frame_mean
    mean = jnp.where(fresh, s.frame_mean + d / jnp.maximum(n, 1), s.frame_mean)
    m2 = jnp.where(fresh, s.frame_m2 + d * (r - mean), s.frame_m2)
    prior = jnp.stack([p.vision_pos_std_m**2, p.vision_rot_std_rad**2])
    floor = jnp.stack([p.vision_pos_std_min_m**2, p.vision_rot_std_min_rad**2])
    measured = jnp.stack([m2[:3].sum(), m2[3:].sum()]) / (3.0 * jnp.maximum(n - 1, 1))
    var = jnp.where(n >= MIN_CALIBRATION_FRAMES, jnp.maximum(measured, floor), prior) if cfg.learn_vision_noise \
        else prior
    pos = s.anchor_pos_m + mean[:3]
    quat = unit(quat_mul(quat_from_rotvec(mean[3:]), s.anchor_quat))
    cov = jnp.diag(jnp.concatenate([jnp.repeat(var / jnp.maximum(n, 1), 3), _moving_prior(p)]))
    return s._replace(pos_m=pos, quat=quat, ref_pos_m=pos, ref_quat=quat, cov=_clone(cov),
                      hist_pos_m=jnp.broadcast_to(pos, s.hist_pos_m.shape),
                      hist_quat=jnp.broadcast_to(quat, s.hist_quat.shape), odom_scale=jnp.zeros(3),
                      drift_pos_m=jnp.zeros(3), drift_rot_rad=jnp.zeros(3),
                      frame_mean=mean, frame_m2=m2, frame_n=n, vision_var=var,
                      frames_used=s.frames_used + fresh.astype(jnp.int32))


def step(cfg: EstimatorConfig, p: EstimatorParams, s: EstimatorState, obs: Observation, odo: OdometryInput,
         holding: jax.Array) -> EstimatorState:
    """One control cycle: while `holding` (the fixture holds the object) calibrate; else
    predict by the odometry of the valid fingers (passive and in contact), push the
    prediction into the history and fuse vision."""
    def moving(s):
        s = predict(cfg, p, s, odo)
        s = s._replace(hist_pos_m=jnp.concatenate([s.pos_m[None], s.hist_pos_m[:-1]]),
                       hist_quat=jnp.concatenate([s.quat[None], s.hist_quat[:-1]]))
        return correct(p, s, obs.object_pos_m, obs.object_quat, obs.vision_fresh)

    # the gait phase is unbatched under vmap: a real branch, one side computed
    return jax.lax.cond(holding, lambda s: calibrate(cfg, p, s, obs), moving, s)


def pose_error(pos_true, quat_true, pos_est, quat_est) -> tuple[jax.Array, jax.Array]:
    """|p_true - p_est| (m) and the angle of R_true R_est^T (rad)."""
    return (jnp.linalg.norm(pos_true - pos_est),
            jnp.linalg.norm(quat_to_rotvec(quat_mul(quat_true, quat_conj(quat_est)))))


__all__ = ["EstimatorState", "OdometryInput", "ODOMETRY", "init", "step", "predict", "correct", "kabsch",
           "rolling_motion", "pose_error"]
