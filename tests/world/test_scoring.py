"""The metrics (scoring.py): each declared once, reported per episode; a dropped or diverged
episode's errors are NaN, its flags and counts kept."""

import jax.numpy as jnp
import numpy as np

from mjx_regrasp.config import EpisodeConfig, load_config
from mjx_regrasp.controller.spec import ControllerSpec
from mjx_regrasp.world import scoring
from mjx_regrasp.world.episode import controller_spec


def test_every_metric_is_reported_once_and_errors_of_dropped_episodes_are_nan():
    s = scoring.init(2, jnp.zeros(3), jnp.array([1.0, 0, 0, 0]))
    batch = {k: np.stack([np.asarray(x)] * 3) for k, x in s.acc.items() if not isinstance(x, tuple)}
    batch["dropped"] = np.array([False, True, False])
    batch["diverged"] = np.array([False, False, True])
    batch["position_error_max_m"] = np.array([2e-4, 5e-2, 1e-4], np.float32)
    batch["orientation_error_max_rad"] = np.array([5e-3, 0.3, 1e-3], np.float32)
    batch["force_error_rms_n"] = (np.array([0.04, 9.0, 0.01]), np.array([4, 4, 4]))
    batch["explore"] = (np.array([[0.1, 0.2]] * 3), np.array([[7, 9]] * 3))
    batch["stability_branch_fraction"] = (np.array([10, 10, 10]), np.array([5, 0, 10]))
    batch["estimate_pos_error_rms_m"] = (np.array([4e-8, 1.0, 4e-8]), np.array([4, 4, 4]))
    batch["estimate_rot_error_rms_rad"] = (np.array([4e-6, 1.0, 4e-6]), np.array([4, 4, 4]))
    batch["meets_bounds"] = ()
    out = scoring.report(s._replace(acc=batch), EpisodeConfig(), visits=2)
    declared = [m.name for m in scoring.METRICS if m.name != "explore"]
    assert [k for k in out if not k.startswith("explore_")] == declared
    assert list(out)[-4:] == ["explore_phi_gain_0", "explore_cycles_0", "explore_phi_gain_1", "explore_cycles_1"]
    np.testing.assert_array_equal(out["meets_bounds"], [True, False, False])
    for m in scoring.METRICS:
        if m.held_only:
            assert np.isfinite(out[m.name][0]) and np.isnan(out[m.name][1:]).all(), m.name
    np.testing.assert_allclose(out["force_error_rms_n"][0], 0.1)
    np.testing.assert_array_equal(out["dropped"], [False, True, False])
    np.testing.assert_array_equal(out["stability_branch_fraction"], [0.5, 0.0, 1.0])
    np.testing.assert_array_equal(out["explore_cycles_1"], [9, 9, 9])


def test_the_controller_is_told_its_spec_and_its_own_latency_assumption():
    """controller_spec: the default config's spec is ControllerSpec() (which the controller's
    own tests use); the vision latency the filter is built for is the sensors' unless the
    controller is told to assume another."""
    assert controller_spec(load_config()) == ControllerSpec()
    late = load_config(overrides=["noise.vision_latency_cycles=3"])
    assert controller_spec(late).vision_latency_cycles == 3
    wrong = load_config(overrides=["noise.vision_latency_cycles=3", "estimator.vision_latency_cycles=0"])
    assert controller_spec(wrong).vision_latency_cycles == 0
