"""Regrasp planner: the static finger gait (paper, Fig. 3) as a schedule over control cycles.

    FIXED   grasp with the object welded in the world (paper phase 1)
    SETTLE  released, all four fingers under force control (S_none, phase 2)
    then for each of K gait cycles, for each finger X in `order` (the paper's R, M, F, T):
      RELAX    X's planned force falls to the touch force          (S_X)
      MOVE     the three passive fingers rotate the object X's share of a step (S_X):
               one step each in the paper's gait; beyond it (gait.thumb_step_share) the
               thumb's visit may take less and the fingers' visits the rest, so a gait
               cycle still turns the object one step per finger
      RETURN   (gait.reposition only, beyond the paper) X lifts off, returns to its
               contact direction at release and comes down to the surface (S_X)
      EXPLORE  X slides over the surface by Algorithm 1             (S_X)
      REGRIP   X's force returns to the planner's grip force        (-> S_none)

The schedule is a pure function of the cycle index, so it traces into lax.scan.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.config.schema import FINGERS
from mjx_regrasp.controller.spec import ControllerSpec

FIXED, SETTLE, RELAX, MOVE, EXPLORE, REGRIP, RETURN = range(7)
PHASES = ("fixed", "settle", "relax", "move", "explore", "regrip", "return")
VISIT_PHASES = (RELAX, MOVE, RETURN, EXPLORE, REGRIP)  # their order within a finger visit
NONE = -1  # no active finger (S_none)


class GaitPhase(NamedTuple):
    phase: jax.Array  # one of FIXED..REGRIP
    visit: jax.Array  # index of the current finger visit (-1 before the gait starts)
    active: jax.Array  # active finger index into FINGERS, NONE in S_none
    next_active: jax.Array  # the finger exploring after this one (defines the next passive set)
    tau: jax.Array  # cycles since the phase began
    blend: jax.Array  # 1 = four-finger force plan, 0 = three-finger plan (active at touch force)
    rotation_rad: jax.Array  # target rotation about the object's x axis


class Schedule(NamedTuple):
    """Static lengths (Python ints) derived from the config."""

    fixed: int
    settle: int
    relax: int
    ret: int  # RETURN cycles (0: the paper's gait)
    move: int
    explore: int
    regrip: int
    visits: int
    order: tuple[int, ...]
    shares: tuple[float, ...]  # per finger of `order`: its visit's MOVE in rotation steps (sum: len(order))

    @property
    def visit_len(self) -> int:
        return self.relax + self.ret + self.move + self.explore + self.regrip

    @property
    def total(self) -> int:
        return self.fixed + self.settle + self.visits * self.visit_len


def step_shares(g) -> tuple[float, ...]:
    """Per finger of g.order, the rotation steps its visit's MOVE turns: the thumb
    gait.thumb_step_share, every other finger an equal part of the rest, so a gait cycle turns
    len(order) steps whatever the share. Why less for the thumb: while it relaxes, the three
    fingers that hold the object all press from one side and friction alone holds it
    (docs/results.md, "the thumb's share of a step")."""
    n = len(g.order)
    if "th" not in g.order or n == 1:
        return (1.0,) * n
    rest = (n - g.thumb_step_share) / (n - 1)
    return tuple(g.thumb_step_share if f == "th" else rest for f in g.order)


def move_cycles(spec: ControllerSpec) -> int:
    """MOVE's length: gait.move_cycles, or longer where gait.move_speed_rad_s asks the
    largest visit's turn to go at that mean speed."""
    g = spec.gait
    if g.move_speed_rad_s <= 0:
        return g.move_cycles
    turn = abs(g.rotation_step_rad) * max(step_shares(g))
    return max(g.move_cycles, math.ceil(turn / (g.move_speed_rad_s * spec.control_dt_s) - 1e-9))


def schedule(spec: ControllerSpec) -> Schedule:
    g = spec.gait
    return Schedule(
        fixed=g.fixed_cycles, settle=g.settle_cycles, relax=g.relax_cycles,
        ret=g.return_cycles if g.reposition else 0, move=move_cycles(spec),
        explore=spec.explore.max_cycles, regrip=g.regrip_cycles,
        visits=min(g.cycles * len(g.order), g.max_visits) if g.max_visits else g.cycles * len(g.order),
        order=tuple(FINGERS.index(f) for f in g.order), shares=step_shares(g),
    )


def smooth(x):
    """0 -> 1 with zero slope at both ends (smoothstep)."""
    x = jnp.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def at(s: Schedule, t: jax.Array, step_rad) -> GaitPhase:
    """The phase at cycle t; `step_rad` (traced) is the rotation per visit."""
    t = jnp.asarray(t)
    order = jnp.asarray(s.order)
    start = s.fixed + s.settle
    u = t - start
    visit = jnp.where(u >= 0, jnp.minimum(u // s.visit_len, s.visits - 1), -1)
    w = jnp.where(u >= 0, u - jnp.maximum(visit, 0) * s.visit_len, 0)
    bounds = np.cumsum([s.relax, s.move, s.ret, s.explore, s.regrip])
    inner = jnp.searchsorted(jnp.asarray(bounds), w, side="right")  # 0..4 (5 = past the end)
    inner = jnp.minimum(inner, 4)  # a zero-length RETURN is skipped: its bound equals MOVE's
    begin = jnp.asarray(np.concatenate([[0], bounds[:-1]]))[inner]
    tau_visit = w - begin
    phase = jnp.where(t < s.fixed, FIXED, jnp.where(u < 0, SETTLE, jnp.asarray(VISIT_PHASES)[inner]))
    tau = jnp.where(t < s.fixed, t, jnp.where(u < 0, t - s.fixed, tau_visit))
    in_gait = (u >= 0) & (u < s.visits * s.visit_len)
    active = jnp.where(in_gait, order[jnp.maximum(visit, 0) % len(s.order)], NONE)
    next_active = order[(jnp.maximum(visit, 0) + 1) % len(s.order)]
    relax_blend = 1.0 - smooth((tau + 1) / s.relax)
    regrip_blend = smooth((tau + 1) / s.regrip)
    blend = jnp.select([phase == RELAX, phase == REGRIP, (phase == MOVE) | (phase == EXPLORE) | (phase == RETURN)],
                       [relax_blend, regrip_blend, 0.0], 1.0)
    blend = jnp.where(in_gait, blend, 1.0)
    # the steps turned before each visit, and each visit's own (the shares over the visits)
    share = np.resize(np.asarray(s.shares, np.float32), max(s.visits, 1))
    before = jnp.asarray(np.concatenate([[0.0], np.cumsum(share)]).astype(np.float32))
    v = jnp.maximum(visit, 0)
    own = jnp.asarray(share)[v]
    after_move = (phase == RETURN) | (phase == EXPLORE) | (phase == REGRIP)
    done_steps = jnp.where(u >= 0, before[v], 0.0) + jnp.where(after_move & in_gait, own, 0.0)
    ramp = jnp.where((phase == MOVE) & in_gait, own * smooth((tau + 1) / s.move), 0.0)
    past_end = u >= s.visits * s.visit_len
    done_steps = jnp.where(past_end, before[-1], done_steps)
    rotation = step_rad * (done_steps + ramp)
    return GaitPhase(phase=phase, visit=visit, active=active, next_active=next_active, tau=tau,
                     blend=blend, rotation_rad=rotation)


def state_names(s: Schedule) -> list[str]:
    """Per visit, the paper's state name (S_R, S_M, S_F, S_T, ...)."""
    letter = {"th": "T", "ff": "F", "mf": "M", "rf": "R"}
    return [f"S_{letter[FINGERS[s.order[v % len(s.order)]]]}" for v in range(s.visits)]
