"""The same episode (sensors, controller, scoring) driving C MuJoCo (`mujoco.mj_step`):
`sim.impl = "mujoco"` for CPU users, and the cross-check of the MJX results.

A batch of episodes lives in `mujoco.batch.Batch` (each episode its mjSTATE_INTEGRATION
row, stepped by MuJoCo's own threads in C: the same values bit for bit as one MjData an
episode under `mj_step`, without the GIL between episodes that capped a Python thread pool
at 8 threads); per control cycle the jitted, vmapped controller computes the servo targets of
a block of episodes in one call, then the batch steps their substeps, then the next call
scores the new states and computes the next targets. Blocks take turns: while one block's
controller runs, the threads step the next block's physics. The controller sees the same
Observations as under MJX: sensors read an `MjView` of the batch's fields.

The loop program fuses one cycle's finish (scoring the state the last targets led to) with
the next cycle's control: one dispatch per cycle, the controller compiled once. Its first
call has no state to score yet: it gets a zero Decision (`_placeholders`) and keeps the
initial state (`first`). What the loop carries from one call to the next (the episode state
and the pending Decision, about 200 arrays) crosses the program's boundary packed into one
array per dtype (`Layout`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import batch as mj_batch

from mjx_regrasp.backends.xla import compiler_options
from mjx_regrasp.config import Config
from mjx_regrasp.world import randomize
from mjx_regrasp.world import scene as scene_mod
from mjx_regrasp.world.episode import Decision, Episode, EpisodeState
from mjx_regrasp.world.params import Params


class MjView(NamedTuple):
    """The mjx.Data fields that sensors and scoring read, taken from MjData (one or a batch)."""

    qpos: jax.Array
    sensordata: jax.Array
    site_xpos: jax.Array
    xpos: jax.Array
    xquat: jax.Array
    site_xmat: jax.Array

    @classmethod
    def of(cls, d: mujoco.MjData) -> MjView:
        return cls(*(jnp.asarray(getattr(d, f)) for f in cls._fields))

    @classmethod
    def fields_of(cls, ds: Sequence[mujoco.MjData]) -> tuple[list[np.ndarray], ...]:
        """Each field's numpy view of every MjData (views of MuJoCo's own buffers, valid as
        long as the MjData: read once, not per cycle)."""
        return tuple([getattr(d, f) for d in ds] for f in cls._fields)

    @classmethod
    def stack_fields(cls, fields: tuple[list[np.ndarray], ...]) -> MjView:
        """numpy arrays of `fields_of`'s views: the jitted controller takes them in at its
        boundary (a jnp.asarray per field cost a dispatch each, a third of a control cycle's
        time at batch 1). One concatenate a field: np.stack's Python loop over the views took
        three times as long (0.30 against 0.10 ms for 64 episodes)."""
        return cls(*(np.concatenate(views).reshape(len(views), *views[0].shape) for views in fields))


def _strong(tree):
    """The same arrays without weak types: the loop feeds each call's outputs to the next,
    and a weak-typed leaf of init's state or of the placeholders against a strong one of
    the cycle's outputs (or back) compiled the cycle program twice (5.8 s each, 2-core CPU)."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=x.dtype), tree)


def _init(ep: Episode, view: MjView, episode, params: Params, ctrl0):
    return _strong(ep.init(view, episode, params, ctrl0))


def _cycle(ep: Episode, s: EpisodeState, view: MjView, pending, params: Params, first: jax.Array):
    """Score the physics state that the last targets led to (not before the first cycle),
    then this cycle's targets: one compiled program for the whole loop."""
    scored, row = ep.finish(s, view, pending)
    s = jax.tree.map(lambda a, b: jnp.where(first, a, b), s, scored)
    dec, z = ep.control(s, params)
    return _strong(s), row, _strong(dec), z


class Layout(NamedTuple):
    """Where each leaf of a pytree of batched arrays (leading episode axis) sits in one
    (episodes, n) array per dtype. Each array in or out of a jitted call costs about 3 us of
    dispatch: the loop's carry as ~200 arrays cost 0.7 ms a cycle (64 episodes, 2-core CPU),
    packed as four 0.05 ms."""

    treedef: Any
    slots: tuple[tuple[str, int, int, tuple[int, ...]], ...]  # (dtype, start, stop, one episode's shape)

    @classmethod
    def of(cls, tree) -> Layout:
        leaves, treedef = jax.tree.flatten(tree)
        ends: dict[str, int] = {}
        slots = []
        for x in leaves:
            dtype, n = np.dtype(x.dtype).name, math.prod(x.shape[1:])
            start = ends.get(dtype, 0)
            slots.append((dtype, start, start + n, tuple(x.shape[1:])))
            ends[dtype] = start + n
        return cls(treedef, tuple(slots))

    def pack(self, tree, xp=jnp) -> dict[str, jax.Array]:
        """The tree's leaves, each flattened per episode, side by side in their dtype's array
        (`xp`: jnp inside a program, np on the host)."""
        groups: dict[str, list] = {}
        for x, (dtype, *_) in zip(jax.tree.leaves(tree), self.slots, strict=True):
            groups.setdefault(dtype, []).append(xp.reshape(x, (x.shape[0], -1)))
        return {dtype: xp.concatenate(xs, axis=1) for dtype, xs in groups.items()}

    def unpack(self, flat: dict[str, jax.Array]):
        n = next(iter(flat.values())).shape[0]
        return jax.tree.unflatten(self.treedef, [flat[dtype][:, a:b].reshape(n, *shape)
                                                 for dtype, a, b, shape in self.slots])


def _without_qpos_log(cfg: Config) -> Config:
    return dataclasses.replace(cfg, episode=dataclasses.replace(cfg.episode, log_qpos=False))


# episodes per controller call: the one program shape, whatever the batch (an episode's values
# depend on neither its batch-mates nor the batch size). 64, the CPU sweeps' chunk: XLA's CPU
# runtime costs about 2 ms a call whatever its size, so smaller blocks cost a sweep dearly
# (`mjx-regrasp bench --mode closed_loop --impl mujoco --batch 64`, one finger visit, 2-core
# CPU: blocks of 8 14,256 physics steps/s, of 64 36,760)
CONTROLLER_BLOCK = 64


class BatchDriver:
    """Episodes of one Episode program on C MuJoCo; `scenes` are the model variants (each
    episode names its row), compiled for impl 'mujoco' or any other impl (their MjModel)."""

    def __init__(self, ep: Episode, scenes: Sequence[scene_mod.Scene], nthread: int | None = None,
                 block: int = CONTROLLER_BLOCK):
        self.ep = ep
        self.scenes = list(scenes)
        self.nthread = max(1, nthread or os.cpu_count() or 1)
        self.block = block
        # episode.log_qpos: the logged qpos is read from the host's MjData, so the program is
        # the one without it (a re-run of an episode with its qpos log compiles nothing new)
        self.log_qpos = ep.cfg.episode.log_qpos
        prog = Episode(ep.scene, _without_qpos_log(ep.cfg)) if self.log_qpos else ep
        opts = compiler_options(ep.cfg.sim)
        self._init = jax.jit(jax.vmap(lambda v, e, p, c: _init(prog, v, e, p, c)), compiler_options=opts)
        cycle = jax.vmap(lambda s, v, pending, p, first: _cycle(prog, s, v, pending, p, first),
                         in_axes=(0, 0, 0, 0, None))

        def packed(carry, v, p, first):
            # the barriers keep the packing out of the cycle's fusions: its values stay bit for
            # bit those of the unpacked program
            s, pending = jax.lax.optimization_barrier(self._layout.unpack(carry))
            p = jax.lax.optimization_barrier(self._param_layout.unpack(p))
            s, row, pending, z = jax.lax.optimization_barrier(cycle(s, v, pending, p, first))
            self._row_layout = Layout.of(row)  # at trace time: what `unpack_row` reads on the host
            return self._layout.pack((s, pending)), self._row_layout.pack(row), z

        self._cycle = jax.jit(packed, compiler_options=opts)
        self._layout: Layout | None = None  # of the carry (EpisodeState, pending Decision); one per Episode
        self._param_layout: Layout | None = None  # of a block's Params
        self._row_layout: Layout | None = None  # of a cycle's LogRow
        self._decision = None  # one episode's Decision shapes
        self._no_pending: dict[int, Decision] = {}  # batch size -> zero Decision placeholders

    def _placeholders(self, s: EpisodeState, params: Params) -> Decision:
        """Zeros shaped like one cycle's Decision, for the first call of the loop program
        (which does not score them). The controller is traced once, for one episode (a
        quarter of the vmapped trace's time), its shapes then given each batch size's axis."""
        n = len(s.t)
        if n not in self._no_pending:
            if self._decision is None:
                one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), (s, params))
                self._decision = jax.eval_shape(self.ep.control, *one)[0]
            self._no_pending[n] = jax.tree.map(lambda x: np.zeros((n, *x.shape), x.dtype), self._decision)
        return self._no_pending[n]

    def pack_params(self, params: Params) -> dict[str, jax.Array]:
        """A block's Params as the loop program takes them, on the device: packed like the
        carry (57 arrays a call cost a third of the dispatch)."""
        if self._param_layout is None:
            self._param_layout = Layout.of(params)
        return jax.device_put(self._param_layout.pack(params, np))

    def unpack_row(self, row: dict[str, jax.Array]):
        """A cycle's LogRow on the host, from the loop program's packed one."""
        return self._row_layout.unpack(jax.tree.map(np.asarray, row))

    def _start(self, view: MjView, episodes: np.ndarray, params: Params, ctrl0: np.ndarray):
        """A block's packed carry after its first cycle, and its first targets (`params`: the
        block's, as they are)."""
        s = jax.tree.map(np.asarray, self._init(view, jnp.asarray(episodes), params, jnp.asarray(ctrl0)))
        carry = (s, self._placeholders(s, params))
        if self._layout is None:
            self._layout = Layout.of(carry)
        carry, _, z = self._cycle(self._layout.pack(carry, np), view, self.pack_params(params), np.asarray(True))
        return carry, z

    def final_state(self, carry) -> EpisodeState:
        """The episode state of a block's packed carry, on the host."""
        return self._layout.unpack(jax.tree.map(np.asarray, carry))[0]

    def run(self, episodes, params: Params, rows: Sequence[int], with_log: bool = False,
            models: Sequence[mujoco.MjModel] | None = None, timings: dict | None = None):
        """(final EpisodeState, log or None), both with a leading episode axis, as the MJX
        program gives. `params` has a leading episode axis; `models` (one per episode)
        replace the variants' MjModels (edited copies).

        The controller runs in blocks of `block` episodes (the last padded with copies of the
        last episode), one compiled program of that shape whatever the batch: an episode's
        values depend on its config, seed and index alone, not on the batch, chunk or process
        it runs in, nor on the episodes beside it (tests/study/test_sweep.py).

        `timings` (a dict): the loop's wall seconds by stage are added to it (`STAGES`)."""
        ep, sc0 = self.ep, self.scenes[0]
        episodes = np.asarray(episodes)
        n = len(episodes)
        variants = [self.scenes[r] for r in rows]
        models = [v.mj_model for v in variants] if models is None else list(models)
        datas = [scene_mod.mj_reset(v) for v in variants]
        ctrl0 = np.stack([v.ctrl0 for v in variants])
        params = jax.tree.map(np.asarray, params)
        blocks = block_rows(n, self.block)
        block_params = [jax.tree.map(lambda a, idx=idx: a[idx], params) for idx in blocks]
        physics = Physics(models, datas, rows, self.nthread, sc0.index.actuators, sc0.index.hold_weld)

        carries, zs = [], []
        for idx, p in zip(blocks, block_params):
            fields = MjView.fields_of([datas[i] for i in idx])
            carry, z = self._start(MjView.stack_fields(fields), episodes[idx], p, ctrl0[idx])
            carries.append(carry), zs.append(z)
        # on the device once, not converted from numpy at every call
        block_params = [self.pack_params(p) for p in block_params]
        del datas
        later = np.asarray(False)
        substeps = sc0.cfg.sim.substeps
        log: list[list] = [[] for _ in blocks]
        clock = _Clock(timings)
        # block by block: while the controller computes one block's next targets (dispatched,
        # not awaited), the threads step the next block's physics
        for t in range(ep.n_cycles):
            fixed = int(t < ep.schedule.fixed)
            for b, (idx, p) in enumerate(zip(blocks, block_params)):
                targets = np.asarray(zs[b])  # row k: episode idx[k]
                clock("targets")
                physics.step(idx, targets, fixed, substeps)
                clock("physics")
                v = physics.view(idx)
                clock("views")
                carries[b], row, zs[b] = self._cycle(carries[b], v, p, later)
                clock("dispatch")
                if with_log and t % ep.log_every == ep.log_every - 1:
                    log[b].append((row, v.qpos if self.log_qpos else None))
        jax.block_until_ready(zs)
        clock("targets")
        s = jax.tree.map(lambda *x: np.concatenate(x)[:n], *map(self.final_state, carries))
        if not with_log or not log[0]:
            return s, None
        # on the host: one XLA stack of thousands of rows (a long run logged finely) took
        # minutes to compile
        stacked = [jax.tree.map(lambda *x: np.stack(x, axis=1), *map(self._host_row, rows)) for rows in log]
        return s, jax.tree.map(lambda *x: np.concatenate(x)[:n], *stacked)

    def _host_row(self, logged) -> Any:
        """A logged cycle's LogRow on the host; with episode.log_qpos, its qpos the state the
        program scored, as it read it (float32 without x64)."""
        row, qpos = logged
        row = self.unpack_row(row)
        if qpos is None:
            return row
        return row._replace(qpos=qpos.astype(jax.dtypes.canonicalize_dtype(qpos.dtype)))


# the stages of one control cycle of the loop, as `BatchDriver.run(timings=...)` counts them:
# waiting for the controller's targets (its compute), the physics threads, reading the MjData
# into the controller's arrays, and dispatching the next controller call
STAGES = ("targets", "physics", "views", "dispatch")


class _Clock:
    """Adds the wall time since the last call to `timings[stage]` (nothing without a dict)."""

    def __init__(self, timings: dict | None):
        self.timings, self.t = timings, time.perf_counter()

    def __call__(self, stage: str) -> None:
        if self.timings is not None:
            now = time.perf_counter()
            self.timings[stage] = self.timings.get(stage, 0.0) + now - self.t
            self.t = now


class Physics:
    """The episodes' C MuJoCo states, in one `mujoco.batch.Batch` per MjData layout (a mesh
    object, the egg, lays out MjData unlike the primitive shapes), each episode stepped on
    its own model (`models`: its variant's, or an edited copy). `datas`: each episode's
    initial MjData; `rows`: its variant (episodes of one variant share a layout)."""

    def __init__(self, models: Sequence[mujoco.MjModel], datas: Sequence[mujoco.MjData], rows: Sequence[int],
                 nthread: int, act, weld: int):
        self.act, self.weld = np.asarray(act), weld
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        layouts: list[mujoco.MjModel] = []  # one model of each layout, in the order first met
        layout_of_row: dict[int, int] = {}
        for i, r in enumerate(rows):
            if r not in layout_of_row:
                k = next((k for k, m in enumerate(layouts) if same_layout(m, models[i])), len(layouts))
                if k == len(layouts):
                    layouts.append(models[i])
                layout_of_row[r] = k
        self.group = np.array([layout_of_row[r] for r in rows])  # episode -> its batch
        self.local = np.zeros(len(rows), int)  # episode -> its row in that batch
        self.batches = []
        for k, m in enumerate(layouts):
            ids = np.flatnonzero(self.group == k)
            b = mj_batch.Batch(m, len(ids), nthread)
            b.set_models([models[i] for i in ids])
            for j, i in enumerate(ids):
                mujoco.mj_getState(models[i], datas[i], b.state[j], spec)
            self.local[ids] = np.arange(len(ids))
            self.batches.append(b)
        # bound once: derived fields are refreshed after every step of a simulation
        self.fields = [{f: b.bind(f) for f in (*MjView._fields, "ctrl", "eq_active")} for b in self.batches]

    def _parts(self, idx: np.ndarray):
        """(batch, rows in it, positions in idx) for each batch that idx's episodes are in."""
        g = self.group[idx]
        return [(k, self.local[idx[g == k]], np.flatnonzero(g == k)) for k in np.unique(g)]

    def step(self, idx: np.ndarray, targets: np.ndarray, fixed: int, substeps: int) -> None:
        """One control cycle of the episodes `idx`: their servo targets (row k: episode
        idx[k]; a repeated episode, a block's padding, steps once with its first row's) on
        the actuators, the fixture's weld on (`fixed` 1) or off, then the substeps. Why the
        first row: an episode's own row comes first, and the padding's copies of it need not
        compute its targets to the same bits (taking the last copy's changed 2 of 68
        benchmark episodes a seed)."""
        for k, local, pos in self._parts(idx):
            local, first = np.unique(local, return_index=True)
            f = self.fields[k]
            f["ctrl"][local[:, None], self.act] = targets[pos[first]]
            f["eq_active"][local, self.weld] = fixed
            self.batches[k].step(local, nstep=substeps)

    def view(self, idx: np.ndarray) -> MjView:
        """The MjView of the episodes `idx`, in that order."""
        parts = self._parts(idx)
        if len(parts) == 1:
            k, local, _ = parts[0]
            return MjView(*(self.fields[k][f][local] for f in MjView._fields))
        out = []
        for f in MjView._fields:
            like = self.fields[parts[0][0]][f]
            x = np.empty((len(idx), *like.shape[1:]), like.dtype)
            for k, local, pos in parts:
                x[pos] = self.fields[k][f][local]
            out.append(x)
        return MjView(*out)


def same_layout(a: mujoco.MjModel, b: mujoco.MjModel) -> bool:
    """Whether b gives MjData a's layout (what one `mujoco.batch.Batch` of a can step)."""
    try:
        mj_batch.Batch(a, 1, 1).set_models([b])
    except mujoco.FatalError:
        return False
    return True


def block_rows(n: int, block: int) -> list[np.ndarray]:
    """Episode rows 0..n-1 in consecutive blocks of `block`, the last padded with n - 1."""
    pad = np.concatenate([np.arange(n), np.full(-n % block, n - 1)]).astype(int)
    return [pad[i:i + block] for i in range(0, len(pad), block)]


def run_episode(ep: Episode, index: int, params: Params, model: mujoco.MjModel | None = None,
                block: int = CONTROLLER_BLOCK):
    """One episode: (final EpisodeState, log with n_logs rows), as backends.mjx.run_episode
    gives for MJX. `model`: a C MuJoCo model to step instead of the scene's (an edited copy,
    e.g. other gravity). The default block gives the episode's values in any batch; block=1
    computes the controller for this episode alone (faster, the values of that program)."""
    one = lambda tree: jax.tree.map(lambda a: a[0], tree)  # noqa: E731
    driver = BatchDriver(ep, [ep.scene], nthread=1, block=block)
    s, log = driver.run([index], jax.tree.map(lambda a: jnp.asarray(a)[None], params), [0], with_log=True,
                        models=None if model is None else [model])
    return one(s), None if log is None else one(log)


@dataclasses.dataclass(frozen=True, eq=False)
class CMujocoBatch:
    """A Backend: the driver over the variants' scenes; with `randomized` axes each episode
    steps an edited copy of its variant's MjModel (its drawn friction, mass, size)."""

    cfg: Config
    episode: Episode
    padded: None  # any number of episodes: the driver runs the controller in fixed blocks
    with_log: bool
    driver: BatchDriver
    randomized: tuple = ()

    def run(self, episodes, params: Params, variants: list[int], draws=None):
        models = None
        if self.randomized:
            m0 = self.driver.scenes[0].mj_model
            geom, body = m0.geom(scene_mod.OBJECT_GEOM).id, m0.body(scene_mod.OBJECT_BODY).id
            models = [randomize.apply_mj(self.driver.scenes[r].mj_model, self.randomized, draws[i], geom, body)
                      for i, r in enumerate(variants)]
        s, log = self.driver.run(episodes, params, variants, self.with_log, models=models)
        return s.score, log


def build(variants: list[Config], padded: None, with_log: bool, randomized: tuple = ()) -> CMujocoBatch:
    """impl 'mujoco': every variant's scene compiled by MuJoCo (no MJX model); any batch size."""
    scenes = [scene_mod.make_scene(c) for c in variants]
    driver = BatchDriver(Episode(scenes[0], variants[0]), scenes)
    return CMujocoBatch(variants[0], driver.ep, None, with_log, driver, randomized)
