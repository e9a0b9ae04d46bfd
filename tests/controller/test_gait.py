"""The finger gait's state sequence and phase timing (gait.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import GaitConfig
from mjx_regrasp.controller import gait
from mjx_regrasp.controller.spec import ControllerSpec


def test_gait_visits_r_m_f_t_with_s_none_between():
    spec = ControllerSpec(gait=GaitConfig.of_preset("paper", cycles=2))
    s = gait.schedule(spec)
    ph = jax.vmap(lambda t: gait.at(s, t, spec.gait.rotation_step_rad))(jnp.arange(s.total))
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
    assert rot[-1] == pytest.approx(8 * spec.gait.rotation_step_rad)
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


def test_gait_with_reposition_inserts_return_after_move():
    spec = ControllerSpec(gait=GaitConfig(reposition=True, cycles=1))
    s, g = gait.schedule(spec), spec.gait
    assert s.ret == g.return_cycles and s.visit_len == (g.relax_cycles + s.ret + g.move_cycles
                                                        + spec.explore.max_cycles + g.regrip_cycles)
    t = np.arange(s.fixed + s.settle + s.visit_len, s.fixed + s.settle + 2 * s.visit_len)  # the second visit
    ph = jax.vmap(lambda x: gait.at(s, x, g.rotation_step_rad))(jnp.asarray(t))
    phase = np.asarray(ph.phase)
    runs = [int(p) for i, p in enumerate(phase) if i == 0 or p != phase[i - 1]]
    assert runs == [gait.RELAX, gait.MOVE, gait.RETURN, gait.EXPLORE, gait.REGRIP]
    # the visit's step is complete and held while the finger returns, on the three-finger plan
    rot = np.asarray(ph.rotation_rad)[phase == gait.RETURN]
    np.testing.assert_allclose(rot, (s.shares[0] + s.shares[1]) * g.rotation_step_rad, rtol=1e-6)
    assert (np.asarray(ph.blend)[phase == gait.RETURN] == 0).all()
    assert gait.schedule(ControllerSpec(gait=GaitConfig.of_preset("paper"))).ret == 0  # the paper's: no RETURN
    assert gait.schedule(ControllerSpec()).ret == g.return_cycles  # the default gait returns


def test_the_rotation_step_is_traced_and_its_sign_mirrors_the_targets():
    """gait.rotation_step_rad enters as an input: one compiled schedule serves steps of either
    sign and size, the targets of -step are those of +step negated, the phases the same."""
    spec = ControllerSpec()
    s = gait.schedule(spec)
    at = jax.jit(jax.vmap(lambda t, step: gait.at(s, t, step), in_axes=(0, None)))
    t = jnp.arange(s.total)
    plus, minus, big = at(t, 0.05), at(t, -0.05), at(t, 0.15)
    np.testing.assert_array_equal(np.asarray(plus.phase), np.asarray(minus.phase))
    np.testing.assert_array_equal(np.asarray(plus.rotation_rad), -np.asarray(minus.rotation_rad))
    np.testing.assert_allclose(np.asarray(big.rotation_rad), 3 * np.asarray(plus.rotation_rad), rtol=1e-6)
    assert at._cache_size() == 1


@pytest.mark.parametrize("share", [0.0, 0.5, 1.0])
def test_the_thumbs_visit_turns_its_share_and_the_fingers_turn_the_rest(share):
    """gait.thumb_step_share: the thumb's MOVE turns that many steps, each other finger's MOVE
    an equal part of the rest, and every gait cycle turns one step per finger, as the
    paper's gait does (1: its equal steps); the turn changes only in MOVE."""
    spec = ControllerSpec(gait=GaitConfig(cycles=2, thumb_step_share=share))
    s, g = gait.schedule(spec), spec.gait
    ph = jax.vmap(lambda t: gait.at(s, t, g.rotation_step_rad))(jnp.arange(s.total))
    phase, active, rot = np.asarray(ph.phase), np.asarray(ph.active), np.asarray(ph.rotation_rad)
    turned = {f: [] for f in range(4)}
    for v in range(s.visits):
        lo = s.fixed + s.settle + v * s.visit_len
        turned[int(active[lo])].append(rot[lo + s.visit_len - 1] - rot[lo - 1])
    rest = (4 - share) / 3
    for f, turns in turned.items():
        np.testing.assert_allclose(turns, (share if f == 0 else rest) * g.rotation_step_rad, rtol=1e-5, atol=1e-7)
    cycle = s.fixed + s.settle + 4 * s.visit_len - 1
    assert rot[cycle] == pytest.approx(4 * g.rotation_step_rad) and rot[-1] == pytest.approx(8 * g.rotation_step_rad)
    assert np.all(np.diff(rot)[phase[1:] != gait.MOVE] == pytest.approx(0.0, abs=1e-7))
    assert gait.schedule(ControllerSpec(gait=GaitConfig.of_preset("paper"))).shares == (1.0,) * 4
