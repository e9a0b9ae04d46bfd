"""RETURN (gait.reposition, beyond the paper): the relaxed fingertip's path (reposition.py)."""

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import GaitConfig
from mjx_regrasp.controller import gait, reposition
from mjx_regrasp.controller.spec import ControllerSpec


def test_return_step_lifts_travels_to_the_lead_direction_and_is_speed_limited():
    """gait.reposition (beyond the paper): the relaxed fingertip's path in RETURN, per cycle,
    shape-blind: remembered directions, distances and normals, and the touch flag."""
    spec = ControllerSpec(gait=GaitConfig(reposition=True))
    g, sch = spec.gait, gait.schedule(spec)
    vmax_m = g.reposition_speed_m_s * spec.control_dt_s
    obj, quat = jnp.array([0.01, -0.04, 0.12]), jnp.array([1.0, 0.0, 0.0, 0.0])  # object x = palm x
    mem = reposition.ReleaseMemory(direction=jnp.tile(jnp.array([0.0, 0.0, 1.0]), (4, 1)),
                                   distance_m=jnp.full(4, 0.03))

    def step(ph, centres, touching=False, measured=None):
        measured = centres if measured is None else measured
        return reposition.step(g, sch, spec.control_dt_s, g.rotation_step_rad, ph, centres, obj, quat, mem,
                               jnp.full(4, touching),
                               measured)

    th = g.rotation_step_rad
    lead_dir = jnp.array([0.0, np.sin(th), np.cos(th)])  # z turned by -step about x

    def phase(tau):
        return gait.GaitPhase(*(jnp.asarray(v) for v in (gait.RETURN, 0, 3, 0, tau, 0.0, 0.0)))

    # mid-way, far from home: full speed, straight towards the lead direction plus the clearance
    far = obj + jnp.array([0.03, 0.0, 0.0])
    dx = step(phase(sch.ret // 2), jnp.tile(far, (4, 1)))
    assert float(jnp.linalg.norm(dx[0])) == pytest.approx(vmax_m, rel=1e-5)
    target = obj + lead_dir * (0.03 + g.reposition_clearance_m + reposition.RETURN_HOVER_M)
    np.testing.assert_allclose(dx[0] / vmax_m, (target - far) / jnp.linalg.norm(target - far), atol=1e-6)
    # on the lead direction mid-way, the tip is held off the surface: it moves outwards
    on_lead = jnp.tile(obj + lead_dir * 0.03, (4, 1))
    up = step(phase(sch.ret // 2), on_lead)
    assert float(up[0] @ lead_dir) > 0.9 * vmax_m
    # flying across it keeps its distance from the centre (the object has turned: its surface
    # there may be farther out than at release); a straight step along the arc's chord dips
    # in by a few percent of its length at most
    wide = obj + jnp.array([0.0, 0.0, 0.045])
    dx_wide = step(phase(sch.ret // 2), jnp.tile(wide, (4, 1)))[0]
    assert float(jnp.linalg.norm(dx_wide)) > 0.5 * vmax_m
    assert float(dx_wide @ (wide - obj)) / 0.045 >= -0.05 * float(jnp.linalg.norm(dx_wide))
    # in the last cycle it comes down to just above the surface (the touch is the force loop's)
    late = phase(sch.ret - 1)
    high = on_lead + lead_dir * g.reposition_clearance_m
    assert float(step(late, high)[0] @ lead_dir) < 0
    # a touch on the way down ends the descent: with the command ahead of the lagging tip,
    # the command comes back to the tip; with none, it stays
    np.testing.assert_allclose(step(late, high, touching=True)[0], 0.0, atol=1e-12)
    behind = high + lead_dir * 1e-3
    np.testing.assert_allclose(step(late, high, touching=True, measured=behind)[0],
                               reposition.RETURN_GAIN * lead_dir * 1e-3, rtol=1e-4, atol=1e-9)  # float32
    # ...but a touch flag while lifting off (the tip starts in contact) does not hold it down
    assert float(step(phase(0), on_lead, touching=True)[0] @ lead_dir) > 0
    # a tip still in touch after the lift-off (pressed on by the object) slides off it at the
    # lift-off speed, not the flight's: a quick slide releases its force in a cycle or two
    lift_m = reposition.RETURN_LIFT_SPEED_M_S * spec.control_dt_s
    stuck = step(phase(sch.ret // 2), jnp.tile(far, (4, 1)), touching=True)
    assert float(jnp.linalg.norm(stuck[0])) == pytest.approx(lift_m, rel=1e-5)
    assert lift_m < 0.5 * vmax_m
