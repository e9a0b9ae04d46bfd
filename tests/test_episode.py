"""The controller closed with MJX physics: episodes hold the sphere through a whole gait
cycle with the paper's noise and meet the paper's error bounds."""

import numpy as np
from presets import FORCE_RMS_MAX_N, ORIENTATION_BOUND_RAD, POSITION_BOUND_M, ROTATION_TOL_RAD

from mjx_regrasp import gait


def test_mjx_episodes_hold_rotate_and_meet_the_papers_bounds(cfg, mjx_batch):
    m, log = mjx_batch
    assert not m["dropped"].any() and not m["diverged"].any()
    target = 4 * cfg.gait.rotation_step_rad
    np.testing.assert_allclose(m["rotation_achieved_rad"], target, atol=ROTATION_TOL_RAD)
    assert (m["position_error_max_m"] < POSITION_BOUND_M).all()
    assert (m["orientation_error_max_rad"] < ORIENTATION_BOUND_RAD).all()
    assert (m["force_error_rms_n"] < FORCE_RMS_MAX_N).all()
    assert (m["regrasps_completed"] == 4).all()
    assert m["meets_bounds"].all()
    # the noise really is there: measured forces scatter around the true ones by ~0.1 N
    resid = log["measured_force_n"] - log["true_force_n"]
    on = log["in_contact"]
    assert 0.07 < resid[on].std() < 0.13


def test_exploring_finger_keeps_the_touch_force(cfg, mjx_batch):
    _, log = mjx_batch
    sel = log["phase"] == gait.EXPLORE
    act = log["active"][sel]
    true_f = np.take_along_axis(log["true_force_n"][sel], act[:, None], 1)[:, 0]
    assert abs(true_f.mean() - cfg.controller.touch_force_n) < 0.05
    # measured 0.90 of explore cycles in contact: at 0.1 N the sliding tip lifts off briefly
    # and the force loop brings it back (the paper's hybrid controller does the same)
    assert (log["in_contact"][sel][np.arange(act.size), act]).mean() > 0.8
