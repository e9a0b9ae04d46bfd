"""An episode's metrics, each declared once: its accumulator's initial value, its update from
one cycle's ground truth, and the reported number(s) it becomes (`METRICS`).

The pose error is the object's TRUE motion since release against the COMMANDED motion:
the target is the true pose at release (the last welded cycle) turned in place by the
gait's commanded rotation about the object's own x axis,
    target_pos = p_true(release),  target_R = R_true(release) R_x(rotation commanded),
    position error = |p_true - target_pos|, orientation error = angle(target_R^T R_true),
maxima over the manipulation phases (RELAX on). Nothing the controller believes enters it,
so a biased or noisy pose estimate cannot hide its own error. The estimate's own error
(true minus believed pose, estimation.pose_error) is reported separately, over the same
cycles. `rotation_achieved_rad` is the true rotation about the object's own x axis
accumulated cycle by cycle (unwrapped: it passes 2 pi), up to a drop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.config import EpisodeConfig
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.core import ControlInfo
from mjx_regrasp.controller.spatial import quat_to_mat


class Truth(NamedTuple):
    """Ground truth of one physics state (scoring and logs only, never the controller)."""

    pos: jax.Array
    quat: jax.Array
    found: jax.Array
    force: jax.Array
    tangential: jax.Array  # (4,) tangential force magnitude
    contact: jax.Array
    pos_err: jax.Array
    ori_err: jax.Array
    rotation_step: jax.Array  # rotation about the object's own x axis since the last cycle
    target_pos: jax.Array
    target_quat: jax.Array
    est_pos_err: jax.Array
    est_rot_err: jax.Array
    vision_pos_err: jax.Array  # the latest vision frame against the same state as the estimate
    vision_rot_err: jax.Array


class Cycle(NamedTuple):
    """What every metric's update may read of one cycle (computed once)."""

    truth: Truth
    info: ControlInfo
    dropped: jax.Array  # () bool, up to and including this cycle (diverged counts as dropped)
    diverged: jax.Array  # () bool, up to and including this cycle
    manip: jax.Array  # () bool: a manipulation cycle (RELAX on) of a held episode
    exploring: jax.Array  # () bool: an EXPLORE cycle of a held episode
    passive: jax.Array  # (4,) the fingers whose force is planned (a regripping finger too)
    end_explore: jax.Array  # () bool: the last EXPLORE cycle of a visit
    end_regrip: jax.Array  # () bool: the last REGRIP cycle of a visit
    visit: jax.Array  # () int, >= 0


class Reporting(NamedTuple):
    ep: EpisodeConfig  # the bounds
    visits: int  # finger visits of the schedule


@dataclasses.dataclass(frozen=True)
class Metric:
    """One metric. `init(visits)` gives its accumulator, `update(acc, cycle)` the next one,
    `report(acc, reporting, out)` its reported columns (numpy, leading axis: episodes) from the
    final accumulator, the bounds and visits, and the columns reported before it."""

    name: str
    init: Callable[[int], Any]
    update: Callable[[Any, Cycle], Any]
    report: Callable[[Any, Reporting, dict], dict[str, np.ndarray]]
    held_only: bool = False  # an error of a held episode: NaN where the episode dropped or diverged


def _where(pred, new, old):
    return jnp.where(pred, new, old)


def _running_max(value: Callable[[Cycle], jax.Array]):
    return lambda a, c: _where(c.manip, jnp.maximum(a, value(c)), a)


def _mean_square(value: Callable[[Cycle], jax.Array]):
    """(sum of squares, count) over manipulation cycles."""
    return lambda a, c: (a[0] + _where(c.manip, value(c) ** 2, 0.0), a[1] + c.manip.astype(jnp.int32))


def _rms(acc) -> np.ndarray:
    return np.sqrt(acc[0] / np.maximum(acc[1], 1))


def _same(name):
    return lambda acc, r, out: {name: acc}


def _per_visit(acc, r: Reporting, out) -> dict[str, np.ndarray]:
    """explore_phi_gain_i, explore_cycles_i and explore_gain_time_i: the best gain's mean
    arrival (cycles), the sum over the visit's EXPLORE cycles of 1 - best gain so far / best
    gain of the visit: 0 where it came at once, half the cycles for a steady climb, within
    [0, cycles]; NaN where phi never rose."""
    gain, cycles, best, best_sum, n = acc
    with np.errstate(divide="ignore", invalid="ignore"):
        arrival = np.where(best > 0, n - best_sum / np.where(best > 0, best, 1.0), np.nan)
    return {k: v for i in range(r.visits)
            for k, v in ((f"explore_phi_gain_{i}", gain[..., i]), (f"explore_cycles_{i}", cycles[..., i]),
                         (f"explore_gain_time_{i}", arrival[..., i]))}


def _force_error(a, c: Cycle):
    ferr = jnp.where(c.passive, c.info.planned_force_n - c.truth.force, 0.0)
    return (a[0] + jnp.where(c.manip, (ferr**2).sum(), 0.0), a[1] + jnp.where(c.manip, c.passive.sum(), 0))


def _explore(a, c: Cycle):
    """Per visit, at the end of its EXPLORE: the gain on the branch followed (since its last
    restart) and the cycles Algorithm 1 ran; over its EXPLORE cycles, the best gain so far,
    the sum of it and their count (the best gain's arrival time: _per_visit)."""
    def at_visit(arr, value, when):
        return arr.at[c.visit].set(jnp.where(when, value, arr[c.visit]))

    gain_now = c.info.phi - c.info.explore.phi_start
    best = jnp.maximum(a[2][c.visit], gain_now)
    return (at_visit(a[0], gain_now, c.end_explore), at_visit(a[1], c.info.explore.converged_at, c.end_explore),
            at_visit(a[2], best, c.exploring), at_visit(a[3], a[3][c.visit] + best, c.exploring),
            at_visit(a[4], a[4][c.visit] + 1, c.exploring))


def _slide(a, c: Cycle):
    """The path the exploring fingertip's contact slides over the object (object frame, so
    the object's own motion is not counted), summed over every visit's EXPLORE: (length,
    last contact, whether there is one)."""
    length, last, have = a
    here = (c.truth.contact[c.info.phase.active] - c.truth.pos) @ quat_to_mat(c.truth.quat)
    touching = c.exploring & c.truth.found[c.info.phase.active]
    step = jnp.where(touching & have, jnp.linalg.norm(here - last), 0.0)
    return length + step, jnp.where(touching, here, last), touching


def _meets_bounds(acc, r: Reporting, out: dict) -> dict[str, np.ndarray]:
    ok = ~out["dropped"] & ~out["diverged"]
    return {"meets_bounds": ok & (out["position_error_max_m"] < r.ep.position_bound_m)
            & (out["orientation_error_max_rad"] < r.ep.orientation_bound_rad)}


ZERO, FALSE = (lambda v: jnp.asarray(0.0)), (lambda v: jnp.asarray(False))  # noqa: E731
SUM0 = lambda v: (jnp.asarray(0.0), jnp.asarray(0))  # noqa: E731

METRICS: tuple[Metric, ...] = (
    Metric("dropped", FALSE, lambda a, c: c.dropped, _same("dropped")),
    Metric("diverged", FALSE, lambda a, c: c.diverged, _same("diverged")),
    Metric("rotation_achieved_rad", ZERO, lambda a, c: a + jnp.where(c.dropped, 0.0, c.truth.rotation_step),
           _same("rotation_achieved_rad")),
    Metric("position_error_max_m", ZERO, _running_max(lambda c: c.truth.pos_err), _same("position_error_max_m"),
           held_only=True),
    Metric("orientation_error_max_rad", ZERO, _running_max(lambda c: c.truth.ori_err),
           _same("orientation_error_max_rad"), held_only=True),
    Metric("force_error_rms_n", SUM0, _force_error, lambda acc, r, out: {"force_error_rms_n": _rms(acc)},
           held_only=True),
    Metric("regrasps_completed", lambda v: jnp.asarray(0),
           lambda a, c: a + (c.end_regrip & ~c.dropped & c.truth.found[jnp.maximum(c.info.phase.active, 0)]
                             ).astype(jnp.int32), _same("regrasps_completed")),
    Metric("meets_bounds", lambda v: (), lambda a, c: a, _meets_bounds),
    Metric("stability_branch_fraction", lambda v: (jnp.asarray(0), jnp.asarray(0)),
           lambda a, c: (a[0] + c.exploring.astype(jnp.int32),
                         a[1] + (c.exploring & c.info.stability_branch).astype(jnp.int32)),
           lambda acc, r, out: {"stability_branch_fraction": acc[1] / np.maximum(acc[0], 1)}),
    Metric("estimate_pos_error_max_m", ZERO, _running_max(lambda c: c.truth.est_pos_err),
           _same("estimate_pos_error_max_m"), held_only=True),
    Metric("estimate_pos_error_rms_m", SUM0, _mean_square(lambda c: c.truth.est_pos_err),
           lambda acc, r, out: {"estimate_pos_error_rms_m": _rms(acc)}, held_only=True),
    Metric("estimate_rot_error_max_rad", ZERO, _running_max(lambda c: c.truth.est_rot_err),
           _same("estimate_rot_error_max_rad"), held_only=True),
    Metric("estimate_rot_error_rms_rad", SUM0, _mean_square(lambda c: c.truth.est_rot_err),
           lambda acc, r, out: {"estimate_rot_error_rms_rad": _rms(acc)}, held_only=True),
    Metric("slide_distance_m", lambda v: (jnp.asarray(0.0), jnp.zeros(3), jnp.asarray(False)), _slide,
           lambda acc, r, out: {"slide_distance_m": acc[0]}),
    Metric("explore", lambda v: (jnp.zeros(max(v, 1)), jnp.zeros(max(v, 1), jnp.int32), jnp.zeros(max(v, 1)),
                                 jnp.zeros(max(v, 1)), jnp.zeros(max(v, 1), jnp.int32)), _explore, _per_visit),
)


class Score(NamedTuple):
    """The scorer's state: each metric's accumulator, and the true pose at release (the
    last welded cycle), which the pose errors are measured from."""

    acc: dict[str, Any]
    release_pos_m: jax.Array  # (3,)
    release_quat: jax.Array  # (4,)


def init(visits: int, pos_m: jax.Array, quat: jax.Array) -> Score:
    return Score(acc={m.name: m.init(visits) for m in METRICS}, release_pos_m=pos_m, release_quat=quat)


def cycle(s: Score, t: jax.Array, qpos: jax.Array, info: ControlInfo, truth: Truth, schedule: gait.Schedule,
          ep: EpisodeConfig) -> Cycle:
    """This cycle's shared quantities: drop and divergence status, the phase masks."""
    ph = info.phase
    diverged = s.acc["diverged"] | ~jnp.all(jnp.isfinite(qpos))
    released = t >= schedule.fixed
    dropped = s.acc["dropped"] | diverged | (released & ~(truth.pos_err < ep.drop_distance_m))
    return Cycle(
        truth=truth, info=info, dropped=dropped, diverged=diverged,
        manip=(ph.phase >= gait.RELAX) & ~dropped,
        exploring=(ph.phase == gait.EXPLORE) & ~dropped,
        passive=(jnp.arange(4) != ph.active) | (ph.phase == gait.REGRIP),
        end_explore=(ph.phase == gait.EXPLORE) & (ph.tau == schedule.explore - 1),
        end_regrip=(ph.phase == gait.REGRIP) & (ph.tau == schedule.regrip - 1) & (t < schedule.total),
        visit=jnp.maximum(ph.visit, 0),
    )


def update(s: Score, c: Cycle, welded: jax.Array) -> Score:
    """Every metric's update, and the release pose while the object is welded."""
    return Score(acc={m.name: m.update(s.acc[m.name], c) for m in METRICS},
                 release_pos_m=c.truth.target_pos, release_quat=jnp.where(welded, c.truth.quat, s.release_quat))


def report(score: Score, ep: EpisodeConfig, visits: int) -> dict[str, np.ndarray]:
    """Per-episode metrics as numpy arrays (leading axis: episodes), in METRICS order; the
    per-visit ones as explore_phi_gain_i, explore_cycles_i. The errors of a dropped or
    diverged episode are NaN: nothing averages them in by mistake."""
    acc = jax.tree.map(np.asarray, score.acc)
    out: dict[str, np.ndarray] = {}
    for m in METRICS:
        out |= m.report(acc[m.name], Reporting(ep, visits), out)
    held = ~out["dropped"] & ~out["diverged"]
    for m in METRICS:
        if m.held_only:
            out[m.name] = np.where(held, out[m.name], np.nan)
    return out
