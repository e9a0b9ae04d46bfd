"""The same controller functions driving C MuJoCo (mujoco.mj_step) in a sequential loop:
the multi-cycle regrasping beyond the paper. The MJX backends' episodes are held to this
driver's in tests/backends/test_sweep_backends.py and test_warp.py."""

import jax
import mujoco
import numpy as np
import pytest
from presets import POSITION_BOUND_M, TINY

from mjx_regrasp.backends import c_mujoco
from mjx_regrasp.config import load_config
from mjx_regrasp.world import params as params_mod
from mjx_regrasp.world import randomize
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Episode, metrics

pytestmark = pytest.mark.slow  # MuJoCo scenes and episode programs: the full suite only

MULTI_CYCLES, STEP_DEG = 3, 8.0  # 12 finger visits x 8 deg = 96 deg (the stretch goal: >= 90 deg)


# of each actuator's range, final servo targets vs the initial grasp (measured 0.10 in the
# default regrasp gait, 0.23 in the paper's order with RETURN); riding round with the object
# instead takes actuators to their limits (1.0)
POSTURE_DRIFT_MAX = 0.3


LIMIT_MARGIN_MIN = 0.05  # of each actuator's range, from either limit, at the end


def test_repositioning_gait_turns_the_sphere_past_90_deg_without_a_drop():
    """Beyond the paper (gait.reposition): in each visit the relaxed finger lifts off and
    returns to its contact direction at release, so over three gait cycles of 8 deg steps the
    fingers stay in their workspace while the sphere turns 96 deg (measured: 0.26 mm, 0.0083
    rad, the least margin 0.10 of a range). C MuJoCo, one episode, the paper's noise. (Without
    it the paper's gait drops after 6 regrasps at ~34 deg: the fingers ride round with the
    object.)"""
    cfg = load_config(overrides=["sim.impl=mujoco", f"gait.cycles={MULTI_CYCLES}", "gait.reposition=true",
                                 f"gait.rotation_step_rad={np.radians(STEP_DEG)}"])
    sc = scene_mod.make_scene(cfg)
    final, _ = c_mujoco.run_episode(Episode(sc, cfg), 0, params_mod.from_config(cfg), block=1)
    m = metrics(final, cfg)
    assert not bool(m["dropped"]) and not bool(m["diverged"])
    assert int(m["regrasps_completed"]) == 4 * MULTI_CYCLES
    assert float(m["rotation_achieved_rad"]) > np.radians(90.0)
    assert float(m["position_error_max_m"]) < POSITION_BOUND_M
    lo, hi = np.asarray(sc.kin.ctrl_lower), np.asarray(sc.kin.ctrl_upper)
    z01 = (np.asarray(final.ctrl.local.z) - lo) / (hi - lo)
    assert np.abs(z01 - (sc.ctrl0 - lo) / (hi - lo)).max() < POSTURE_DRIFT_MAX
    assert np.minimum(z01, 1.0 - z01).min() > LIMIT_MARGIN_MIN


def test_blocks_take_turns_and_each_episode_gets_its_own_values():
    """Five episodes in controller blocks of two (three blocks, the last padded): while one
    block's controller runs the threads step the next block's physics; every episode's values
    are those it gets alone (its block padded with copies of it), bit for bit. The loop's
    stages are timed when asked."""
    cfg = load_config(overrides=[*TINY, "sim.impl=mujoco"])
    sc = scene_mod.make_scene(cfg)
    ep = Episode(sc, cfg)
    driver = c_mujoco.BatchDriver(ep, [sc], nthread=2, block=2)
    p = params_mod.broadcast(params_mod.from_config(cfg), 5)
    timings = {}
    together, _ = driver.run(np.arange(5), p, [0] * 5, timings=timings)
    assert set(timings) == set(c_mujoco.STAGES) and all(v > 0 for v in timings.values())
    m = metrics(together, cfg)
    assert not m["dropped"].any()
    one = params_mod.broadcast(params_mod.from_config(cfg), 1)
    for e in (0, 3, 4):
        alone, _ = driver.run(np.array([e]), one, [0])
        for k, v in metrics(alone, cfg).items():
            np.testing.assert_array_equal(v[0], m[k][e], err_msg=f"episode {e}: {k}")


def test_a_qpos_log_is_read_from_the_host_and_compiles_nothing_new(sweep_reference):
    """episode.log_qpos on C MuJoCo: the loop program is the one without it, so the persistent
    compile cache serves it (no cache miss; the first run, the tests' reference sweep's own
    program, is served too once that sweep has run), the episode is the same, and each logged
    row's qpos is the state that row scored: the last one the final state, as the program read
    it (float32)."""
    base = [*TINY, "sim.impl=mujoco"]
    cfg = load_config(overrides=base)
    sc = scene_mod.make_scene(cfg)
    p = params_mod.from_config(cfg)
    plain, _ = c_mujoco.run_episode(Episode(sc, cfg), 0, p)
    misses = []

    def count(event, **_):
        misses.append(event == "/jax/compilation_cache/cache_misses")

    cfg_q = load_config(overrides=[*base, "episode.log_qpos=true"])
    ep_q = Episode(sc, cfg_q)
    jax.monitoring.register_event_listener(count)
    try:
        final, log = c_mujoco.run_episode(ep_q, 0, p)
    finally:
        jax.monitoring.unregister_event_listener(count)
    assert misses and not any(misses)  # events were seen, none a miss
    assert log.qpos.shape == (ep_q.n_logs, sc.mj_model.nq) and log.qpos.dtype == np.float32
    np.testing.assert_array_equal(log.qpos[-1], np.asarray(final.data.qpos))
    assert np.abs(np.diff(log.qpos, axis=0)).max() > 0
    for k, v in metrics(plain, cfg).items():
        np.testing.assert_array_equal(v, metrics(final, cfg_q)[k], err_msg=k)


def test_the_batch_steps_every_layout_as_one_mjdata_an_episode_would():
    """`Physics` (mujoco.batch): episodes of two MjData layouts (the egg's mesh against the
    sphere), one of them on an edited model copy, stepped over welded and released cycles of
    servo targets, read back in any order with repeats (a block's padding, whose targets are
    its first row's): bit for bit what one MjData an episode under `mujoco.mj_step` gives."""
    scenes = [scene_mod.make_scene(load_config(overrides=["sim.impl=mujoco", f"object.shape={shape}"]))
              for shape in ("sphere", "egg")]
    rows = [0, 1, 0, 1, 1]
    models = [scenes[r].mj_model for r in rows]
    models[2] = randomize.apply_mj(models[2], (randomize.Axis("object.friction", 0.5, 0.5),), [0.5],
                                   models[2].geom(scene_mod.OBJECT_GEOM).id, models[2].body(scene_mod.OBJECT_BODY).id)
    sc = scenes[0]
    act, weld, sub = sc.index.actuators, sc.index.hold_weld, sc.cfg.sim.substeps
    datas = [scene_mod.mj_reset(scenes[r]) for r in rows]
    physics = c_mujoco.Physics(models, [scene_mod.mj_reset(scenes[r]) for r in rows], rows, 2, act, weld)
    assert len(physics.batches) == 2
    rng = np.random.default_rng(0)
    idx = np.array([4, 0, 2, 2, 1, 3])
    for t in range(12):
        fixed = int(t < 3)
        targets = np.stack([scenes[r].ctrl0 for r in rows]) + 0.02 * rng.standard_normal((len(rows), len(act)))
        block = targets[idx]
        block[3] += 0.05  # episode 2's second row: a repeated episode steps with its first row's
        physics.step(idx, block, fixed, sub)
        for i, d in enumerate(datas):
            d.ctrl[act], d.eq_active[weld] = targets[i], fixed
            mujoco.mj_step(models[i], d, nstep=sub)
        view = physics.view(idx)
        for field in c_mujoco.MjView._fields:
            expected = np.stack([getattr(datas[i], field) for i in idx])
            np.testing.assert_array_equal(getattr(view, field), expected, err_msg=f"cycle {t}: {field}")
    assert np.abs(view.qpos - np.stack([scene_mod.mj_reset(scenes[r]).qpos for r in np.asarray(rows)[idx]])).max() > 0
