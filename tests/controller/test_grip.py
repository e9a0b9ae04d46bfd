"""The load-following grip (controller/grip.py) against loads whose answer is known: the
fingertips' forces summing to a weight, under internal forces that cancel."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_regrasp.config import ControllerConfig, EstimatorConfig, ExplorationConfig, GaitConfig
from mjx_regrasp.controller import gait, grip
from mjx_regrasp.controller.params import ControlParams, params_of
from mjx_regrasp.controller.spec import ControllerSpec

SPEC = ControllerSpec()
SCHEDULE = gait.schedule(SPEC)
PARAMS = ControlParams(controller=params_of(ControllerConfig()), explore=params_of(ExplorationConfig()),
                       estimator=params_of(EstimatorConfig()), gait=params_of(GaitConfig()))
PAPER = PARAMS._replace(gait=params_of(GaitConfig.of_preset("paper")))
# internal forces of a three-finger squeeze: large, and summing to zero
SQUEEZE_N = np.array([[0.0, 0.0, 3.0], [0.0, 2.6, -1.5], [0.0, -2.6, -1.5], [0.0, 0.0, 0.0]])


def forces(weight_n: float) -> jnp.ndarray:
    """(4, 3) fingertip forces on an object of this weight (palm -y is down): the squeeze plus
    a third of the weight's support on each of three fingers."""
    support = np.zeros((4, 3))
    support[:3, 1] = weight_n / 3.0
    return jnp.asarray(SQUEEZE_N + support, jnp.float32)


@pytest.fixture(scope="module")
def run(hand):
    """(contact forces (4, 3), first cycle, params, cycles) -> the grip after them, and the
    largest change from one cycle to the next (jitted once per cycle count)."""
    clean = hand[2]

    @functools.partial(jax.jit, static_argnums=3)
    def go(f, t0, params, cycles=300):
        def body(s, t):
            ph = gait.at(SCHEDULE, t, params.gait.rotation_step_rad)
            s1 = grip.step(s, clean._replace(contact_force_n=f), ph, params, SPEC.control_dt_s)
            return s1, jnp.abs(s1.grip_n - s.grip_n)

        s, change = jax.lax.scan(body, grip.init(params), t0 + jnp.arange(cycles))
        return s, change.max()

    return go


def test_the_grip_rises_for_a_heavier_object_and_not_for_the_grasps_internal_forces(run):
    p = PARAMS.controller
    base, ceiling = float(p.grip_force_n), float(PARAMS.gait.load_grip_max_n)
    grips = []
    for weight in (0.0, 0.5, 1.5, 1.9, 3.0):
        s, change = run(forces(weight), jnp.asarray(SCHEDULE.fixed), PARAMS, 300)
        want = min(max(float(p.grip_per_load) * weight, base), ceiling)
        assert float(s.grip_n) == pytest.approx(want, rel=0.02), weight
        assert float(change) <= float(p.grip_rise_n_s) * SPEC.control_dt_s + 1e-6
        grips.append(float(s.grip_n))
    assert grips[0] == pytest.approx(base)  # a 3 N squeeze with no load: the base grip
    assert grips[1] < grips[2] < grips[3] < grips[4] == pytest.approx(ceiling)  # 50 g to 300 g: it rises


def test_while_the_fixture_holds_the_object_and_in_the_paper_preset_the_grip_is_constant(run):
    base = float(PARAMS.controller.grip_force_n)
    s, change = run(forces(3.0), jnp.asarray(0), PARAMS, SCHEDULE.fixed)  # the weld carries the load
    assert float(s.grip_n) == base and float(change) == 0.0
    np.testing.assert_array_equal(np.asarray(s.load_n), 0.0)
    assert float(PAPER.gait.load_grip_max_n) == 0.0
    s, change = run(forces(3.0), jnp.asarray(SCHEDULE.fixed), PAPER, 300)
    assert float(s.grip_n) == base and float(change) == 0.0
