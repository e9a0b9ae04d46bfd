"""The metrics (scoring.py): each declared once, reported per episode; a dropped or diverged
episode's errors are NaN, its flags and counts kept."""

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.config import EpisodeConfig, load_config, static_values
from mjx_regrasp.controller.spec import ControllerSpec
from mjx_regrasp.world import params as params_mod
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
    batch["explore"] = (np.array([[0.1, 0.2]] * 3), np.array([[7, 9]] * 3), np.array([[0.1, 0.2]] * 3),
                        np.array([[0.3, 0.2]] * 3), np.array([[4, 9]] * 3))
    batch["stability_branch_fraction"] = (np.array([10, 10, 10]), np.array([5, 0, 10]))
    batch["estimate_pos_error_rms_m"] = (np.array([4e-8, 1.0, 4e-8]), np.array([4, 4, 4]))
    batch["estimate_rot_error_rms_rad"] = (np.array([4e-6, 1.0, 4e-6]), np.array([4, 4, 4]))
    batch["slide_distance_m"] = (np.array([3e-3, 1e-3, 0.0]), np.zeros((3, 3)), np.zeros(3, bool))
    batch["meets_bounds"] = ()
    out = scoring.report(s._replace(acc=batch), EpisodeConfig(), visits=2)
    declared = [m.name for m in scoring.METRICS if m.name != "explore"]
    assert [k for k in out if not k.startswith("explore_")] == declared
    assert list(out)[-6:] == ["explore_phi_gain_0", "explore_cycles_0", "explore_gain_time_0", "explore_phi_gain_1",
                              "explore_cycles_1", "explore_gain_time_1"]
    np.testing.assert_allclose(out["explore_gain_time_0"], 4 - 0.3 / 0.1)  # best 0.1 on 3 of 4 cycles: 1 late
    np.testing.assert_allclose(out["explore_gain_time_1"], 8.0)  # the best gain on the last of 9 cycles
    np.testing.assert_array_equal(out["meets_bounds"], [True, False, False])
    for m in scoring.METRICS:
        if m.held_only:
            assert np.isfinite(out[m.name][0]) and np.isnan(out[m.name][1:]).all(), m.name
    np.testing.assert_allclose(out["force_error_rms_n"][0], 0.1)
    np.testing.assert_array_equal(out["dropped"], [False, True, False])
    np.testing.assert_array_equal(out["stability_branch_fraction"], [0.5, 0.0, 1.0])
    np.testing.assert_array_equal(out["explore_cycles_1"], [9, 9, 9])
    np.testing.assert_array_equal(out["slide_distance_m"], [3e-3, 1e-3, 0.0])


def _cycle(contact_m, pos_m, exploring, found=True):
    """A cycle of finger 0 exploring (or not), the object at pos_m unrotated."""
    contact = jnp.zeros((4, 3)).at[0].set(jnp.asarray(contact_m, jnp.float32))
    truth = scoring.Truth(*([jnp.zeros(())] * len(scoring.Truth._fields)))._replace(
        contact=contact, pos=jnp.asarray(pos_m, jnp.float32), quat=jnp.array([1.0, 0, 0, 0]),
        found=jnp.array([found, True, True, True]))

    class Info:
        class phase:  # noqa: N801 (a stand-in for the gait phase)
            active = jnp.asarray(0)

    return scoring.Cycle(truth=truth, info=Info, dropped=False, diverged=False, manip=True,
                         exploring=jnp.asarray(exploring), passive=None, end_explore=False, end_regrip=False, visit=0)


def test_the_slide_distance_is_the_contacts_path_on_the_object_while_exploring():
    """Object-frame path of the exploring contact: the object carrying the contact along is no
    slide, a cycle out of contact or outside EXPLORE breaks the path (no jump is counted)."""
    slide = next(m for m in scoring.METRICS if m.name == "slide_distance_m")
    a = slide.init(1)
    for contact, pos, exploring, found in [
        ([0.0, 0, 0], [0.0, 0, 0], True, True),
        ([1e-3, 0, 0], [0.0, 0, 0], True, True),     # slides 1 mm
        ([3e-3, 0, 0], [2e-3, 0, 0], True, True),     # the object moved it 2 mm: no slide
        ([9e-3, 0, 0], [2e-3, 0, 0], True, False),    # out of contact: nothing, and the path breaks
        ([9e-3, 0, 0], [2e-3, 0, 0], True, True),     # back in contact: the jump is not counted
        ([9e-3, 3e-3, 0], [2e-3, 0, 0], False, True),  # not exploring
        ([9e-3, 0, 4e-3], [2e-3, 0, 0], True, True),  # the path broke outside EXPLORE
        ([9e-3, 0, 6e-3], [2e-3, 0, 0], True, True),  # slides 2 mm
    ]:
        a = slide.update(a, _cycle(contact, pos, exploring, found))
    np.testing.assert_allclose(float(a[0]), 3e-3, rtol=1e-5)


def test_the_controller_is_told_its_spec_and_its_own_latency_assumption():
    """controller_spec: the default config's spec is ControllerSpec() (which the controller's
    own tests use), and a latency does not change it (traced: one program for every delay);
    the vision latency the filter assumes (Params.control) is the sensors' unless the
    controller is told to assume another."""
    assert controller_spec(load_config()) == ControllerSpec()
    late = load_config(overrides=["noise.vision_latency_cycles=3"])
    assert static_values(late) == static_values(load_config())
    assert int(params_mod.from_config(late).control.estimator.vision_latency_cycles) == 3
    wrong = load_config(overrides=["noise.vision_latency_cycles=3", "estimator.vision_latency_cycles=0"])
    assert int(params_mod.from_config(wrong).control.estimator.vision_latency_cycles) == 0


def test_the_gain_time_is_the_best_gains_mean_arrival():
    """Gains 0, 1, 2, 1 over four EXPLORE cycles of visit 0: best so far 0, 1, 2, 2 of 2 ->
    (1 + 0.5 + 0 + 0) = 1.5 cycles late; a fall after the best does not count."""
    explore = next(m for m in scoring.METRICS if m.name == "explore")
    a = explore.init(1)
    for k, g in enumerate([0.0, 1.0, 2.0, 1.0]):
        info = type("Info", (), {"phi": jnp.asarray(g), "explore": type("E", (), {"phi_start": jnp.asarray(0.0),
                                                                                  "converged_at": jnp.asarray(4)})})
        c = scoring.Cycle(truth=None, info=info, dropped=False, diverged=False, manip=True, exploring=jnp.asarray(True),
                          passive=None, end_explore=jnp.asarray(k == 3), end_regrip=False, visit=0)
        a = explore.update(a, c)
    out = explore.report(jax.tree.map(lambda x: np.asarray(x)[None], a), scoring.Reporting(EpisodeConfig(), 1), {})
    np.testing.assert_allclose(out["explore_gain_time_0"], [1.5])
    np.testing.assert_allclose(out["explore_phi_gain_0"], [1.0])  # the gain at the end
