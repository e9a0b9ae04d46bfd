"""The simulated world: hand + sphere in C MuJoCo and MJX (impl 'jax' or 'warp'; impl
'mujoco' keeps the C MuJoCo model alone, `Scene.model` is None).

`make_scene(cfg)` compiles the MJCF with the configured object (through MjSpec, no XML
editing), solves the initial grasp (the paper's phase 1 assumes the grasp points known),
and puts the model on the device. `reset` gives the initial grasp with the object
welded in place; `set_object_fixed` switches the weld inside a jitted rollout;
`step` runs the physics substeps of one control cycle under `lax.scan`; `open_loop` runs
cycles of physics alone.

Only this module and `sensors` touch `mjx.Data`; the controller sees Observations.
Batched model variants (object and grasp values per episode) are in `models`.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import importlib.util
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_regrasp.config import FINGERS, Config, to_dict
from mjx_regrasp.controller import kinematics
from mjx_regrasp.controller.spatial import quat_mul
from mjx_regrasp.world import grasp_cache, grasp_synthesis, hand_model, objects

if TYPE_CHECKING:
    from mujoco import mjx


def _mjx():
    """mujoco.mjx, imported on first use: importing it loads mujoco_warp's kernels (4-5 s on
    a 2-core CPU), which sim.impl = "mujoco" never uses."""
    from mujoco import mjx
    return mjx

SCENE_FILE = "scene.xml"
HAND_FILE = "shadow_e3m5_right.xml"
OBJECT_BODY = "object"
OBJECT_GEOM = "object"
HOLD_WELD = "hold_object"
OBJECT_MESH = "object_mesh"
OBJECT_PRIORITY = 1  # above the hand's geoms (0): contacts take the object's friction
# MJX has no ellipsoid-box or cylinder-box collision (the palm is a box): for these shapes
# the palm and the object do not collide, in every backend alike. Grasp synthesis keeps the
# palm `grasp.link_clearance_m` away at the start, as every link; a dropped object falls
# through the palm, which changes nothing that is measured.
NO_PALM_COLLISION = ("ellipsoid", "cylinder")
GEOM_TYPES = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
              "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER}


class ModelError(RuntimeError):
    """The model file is missing or not a valid scene for this package."""


def models_dir() -> Path:
    """Installed wheels carry the models inside the package; a source tree has them at the top."""
    packaged = Path(str(importlib.resources.files("mjx_regrasp"))) / "models"
    if (packaged / SCENE_FILE).is_file():
        return packaged
    return Path(__file__).resolve().parents[2] / "models"


def _load_spec(path: Path) -> mujoco.MjSpec:
    if not path.is_file():
        raise ModelError(f"model file {path} does not exist")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # mujoco raises ValueError with the parser's message
        raise ModelError(f"model file {path} is not valid MJCF: {e}") from e


def palm_pose(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and rotation (3, 3) of the fixed palm frame."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    b = m.body(kinematics.PALM_BODY).id
    return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()


def build_mj_model(cfg: Config, path: Path | None = None, object_pos_palm_m=None,
                   object_quat_palm=None) -> mujoco.MjModel:
    """Compile the scene with the configured object, start pose and solver options. The
    object's centre: `object_pos_palm_m`, else grasp.object_pos_palm_m, else the synthesis
    seed (make_scene places it where grasp synthesis says)."""
    path = models_dir() / SCENE_FILE if path is None else Path(path)
    spec = _load_spec(path)
    try:
        geom = spec.geom(OBJECT_GEOM)
        body = spec.body(OBJECT_BODY)
        weld = spec.equality(HOLD_WELD)
    except Exception as e:
        raise ModelError(f"model file {path} lacks the object geom/body or the hold weld: {e}") from e
    if geom is None or body is None or weld is None:
        raise ModelError(f"model file {path} lacks '{OBJECT_GEOM}' geom, '{OBJECT_BODY}' body or '{HOLD_WELD}' weld")
    o = cfg.object
    if o.shape == "egg":
        verts, faces = objects.egg_mesh(o.half_extents_m)
        mesh = spec.add_mesh()
        mesh.name = OBJECT_MESH
        mesh.uservert = verts.reshape(-1).tolist()
        mesh.userface = faces.reshape(-1).tolist()
        geom.type = mujoco.mjtGeom.mjGEOM_MESH
        geom.meshname = OBJECT_MESH
    else:
        geom.type = GEOM_TYPES[o.shape]
        geom.size = objects.geom_size(o)
    if o.shape in NO_PALM_COLLISION:
        exclude = spec.add_exclude()
        exclude.bodyname1, exclude.bodyname2 = kinematics.PALM_BODY, OBJECT_BODY
    geom.mass = o.mass_kg
    geom.friction = [o.friction, o.torsional_friction_m, o.rolling_friction_m]
    # MuJoCo takes the larger of two geoms' frictions unless one has priority: without it a
    # fingertip's mu = 1 would override any object friction below 1. The object's values are
    # the contact's.
    geom.priority = OBJECT_PRIORITY
    spec.option.timestep = cfg.sim.timestep_s
    spec.option.iterations = cfg.sim.solver_iterations
    spec.option.ls_iterations = cfg.sim.ls_iterations
    cones = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
    spec.option.cone = cones[cfg.sim.cone]
    spec.option.impratio = cfg.sim.impratio
    m = spec.compile()
    palm_pos, palm_rot = palm_pose(m)
    if object_pos_palm_m is None:
        object_pos_palm_m = cfg.grasp.object_pos_palm_m or grasp_synthesis.SEED_CENTRE_M
    if object_quat_palm is None:
        object_quat_palm = cfg.grasp.object_quat_palm or grasp_synthesis.SEED_QUAT
    pose = grasp_synthesis.object_qpos(palm_pos, palm_rot, object_pos_palm_m, object_quat_palm)
    body.pos, body.quat = pose[:3], pose[3:]
    try:
        return spec.compile()
    except Exception as e:
        raise ModelError(f"model file {path} does not compile: {e}") from e


def build_hand_model(path: Path | None = None) -> mujoco.MjModel:
    """The hand alone: what the controller's kinematics are allowed to know."""
    path = models_dir() / HAND_FILE if path is None else Path(path)
    return _load_spec(path).compile()


@dataclasses.dataclass(frozen=True)
class SceneIndex:
    """Static addresses into mjx.Data (numpy ints: fixed at trace time)."""

    hand_qpos: np.ndarray  # (17,) in kinematics.HAND_JOINTS order
    hand_dof: np.ndarray  # (17,)
    actuators: np.ndarray  # (14,) in kinematics.HAND_ACTUATORS order
    object_body: int
    object_qpos: np.ndarray  # (7,)
    object_dof: np.ndarray  # (6,)
    tip_sites: np.ndarray  # (4,) in FINGERS order
    touch_adr: np.ndarray  # (4,) start of each contact sensor's 10 values
    hold_weld: int
    palm_pos: np.ndarray  # (3,) world
    palm_rot: np.ndarray  # (3, 3) world <- palm


def make_index(m: mujoco.MjModel) -> SceneIndex:
    obj = m.body(OBJECT_BODY)
    jnt = m.body_jntadr[obj.id]
    if m.body_jntnum[obj.id] != 1 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
        raise ModelError("the object must have exactly one free joint")
    touch = []
    for f in FINGERS:
        s = m.sensor(f"{f}_touch")
        if s.type[0] != mujoco.mjtSensor.mjSENS_CONTACT or s.dim[0] != 13:
            raise ModelError(f"sensor {f}_touch must be a contact sensor with data='found force pos normal tangent'")
        touch.append(s.adr[0])
    palm_pos, palm_rot = palm_pose(m)
    return SceneIndex(
        hand_qpos=hand_model.hand_joint_qpos_adr(m),
        hand_dof=np.array([m.joint(j).dofadr[0] for j in kinematics.HAND_JOINTS]),
        actuators=hand_model.hand_actuator_ids(m),
        object_body=int(obj.id),
        object_qpos=m.jnt_qposadr[jnt] + np.arange(7),
        object_dof=m.jnt_dofadr[jnt] + np.arange(6),
        tip_sites=np.array([m.site(f"{f}_tip_centre").id for f in FINGERS]),
        touch_adr=np.array(touch),
        hold_weld=int(m.equality(HOLD_WELD).id),
        palm_pos=palm_pos,
        palm_rot=palm_rot,
    )


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """Everything compiled for one configuration (hashed by identity: safe as a jit/cache key)."""

    cfg: Config
    mj_model: mujoco.MjModel
    model: mjx.Model | None  # None for sim.impl = "mujoco"
    kin: kinematics.HandKinematics
    index: SceneIndex
    qpos0: np.ndarray  # (nq,) initial grasp (fingertips touching the object)
    ctrl0: np.ndarray  # (14,) initial servo targets (pressing in by squeeze_m)
    grasp: grasp_synthesis.Grasp  # where the object and the contacts are at the start (set-up only)


def fastest_impl() -> str:
    """What `sim.impl = "auto"` runs on: MJX-Warp on a GPU where warp-lang is installed, MJX-JAX
    on a GPU without it, C MuJoCo on all host cores without a GPU (docs/results.md: warp 3.6x
    jax on an H100; C MuJoCo 8x MJX-JAX on a 2-core CPU). It asks JAX for its default backend,
    which starts JAX: a run of several processes joins them first (backends.init_distributed)."""
    if jax.default_backend() == "cpu":
        return "mujoco"
    return "warp" if importlib.util.find_spec("warp") is not None else "jax"


def resolve_impl(cfg: Config) -> Config:
    """cfg with `sim.impl = "auto"` replaced by what it runs on here (the same cfg otherwise):
    called once where a run starts, so manifests name the backend that ran."""
    if cfg.sim.impl != "auto":
        return cfg
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, impl=fastest_impl()))


def _check_impl(impl: str) -> None:
    if impl == "warp":
        try:
            import warp  # noqa: F401
        except ImportError as e:
            raise ModelError(
                "sim.impl='warp' needs the warp-lang package: pip install 'mjx-regrasp[gpu]' "
                "(or pip install warp-lang)"
            ) from e


# a process keeps every grasp it found (about 1 kB each): a sweep synthesises its drawn objects
# before its chunks run and asks for them again as each chunk builds its scenes, and with 256
# kept the benchmark's 365 grasps of 512 objects were each synthesised twice
GRASPS_KEPT = 8192


@functools.lru_cache(maxsize=GRASPS_KEPT)
def _grasp_cached(cfg: Config, path: Path | None) -> grasp_synthesis.Grasp | grasp_synthesis.GraspError:
    """The grasp, or the GraspError of an object without one: from this process's memory,
    else the disk cache (grasp_cache), else grasp synthesis (and then kept on disk)."""
    files = list(models_dir().glob("*.xml")) if path is None else [path.resolve(), *path.resolve().parent.glob("*.xml")]
    name = grasp_cache.key(to_dict(cfg), files)
    kept = grasp_cache.load(name)
    if kept is not None:
        return kept
    m = build_mj_model(cfg, path)
    index = make_index(m)
    kin = hand_model.from_mj_model(build_hand_model() if path is None else m)
    try:
        result = grasp_synthesis.synthesize(cfg, m, kin, index.hand_qpos, index.object_qpos, index.palm_pos,
                                            index.palm_rot)
    except grasp_synthesis.GraspError as err:
        result = err
    grasp_cache.save(name, result)
    return result


def grasp_for(cfg: Config, path: Path | None = None) -> grasp_synthesis.Grasp:
    """The initial grasp of cfg's object (grasp synthesis). It depends on the object, the
    grasp settings, the model file, the grasp-matrix length scale, the force plan the
    closure is checked with and whether the gait returns the fingers (the carry preference)
    alone, and is deterministic: computed once per process for each (a frozen Config is its
    own key) and kept on disk for later runs of the same code (grasp_cache).
    Raises grasp_synthesis.GraspError."""
    c = cfg.controller
    plan = {"force_plan": c.force_plan} | ({"friction_plan_min_share": c.friction_plan_min_share,
                                            "friction_plan_sharpness": c.friction_plan_sharpness}
                                           if c.force_plan == "friction" else {})
    key = Config(object=cfg.object, grasp=cfg.grasp,
                 controller=dataclasses.replace(Config().controller, char_length_m=c.char_length_m, **plan),
                 gait=dataclasses.replace(Config().gait, reposition=cfg.gait.reposition))
    result = _grasp_cached(key, None if path is None else Path(path))
    if isinstance(result, grasp_synthesis.GraspError):
        raise grasp_synthesis.GraspError(str(result))
    return result


def make_scene(cfg: Config, path: Path | None = None) -> Scene:
    """Compile the scene, synthesise (or check) the initial grasp, place the object there
    and put the model on the device. Raises grasp_synthesis.GraspError (a ConfigError)
    naming the constraint no grasp could meet. `sim.impl = "auto"` is resolved here."""
    cfg = resolve_impl(cfg)
    _check_impl(cfg.sim.impl)
    grasp = grasp_for(cfg, path)
    m = build_mj_model(cfg, path, grasp.object_pos_palm_m, grasp.object_quat_palm)
    index = make_index(m)
    kin = hand_model.from_mj_model(build_hand_model() if path is None else m)
    qpos0 = m.qpos0.copy()
    qpos0[index.hand_qpos] = np.asarray(kinematics.joints_from_ctrl(kin, jnp.asarray(grasp.z_touch)))
    # this process's own device (several processes: the first device of all is process 0's)
    device = jax.local_devices()[0]
    model = None if cfg.sim.impl == "mujoco" else _mjx().put_model(m, device=device, impl=cfg.sim.impl)
    return Scene(cfg=cfg, mj_model=m, model=model, kin=kin, index=index, qpos0=qpos0, ctrl0=grasp.z_press,
                 grasp=grasp)


def mj_reset(scene: Scene) -> mujoco.MjData:
    """The initial grasp in C MuJoCo (the reference for MJX tests and the CPU path)."""
    d = mujoco.MjData(scene.mj_model)
    d.qpos[:] = scene.qpos0
    d.ctrl[scene.index.actuators] = scene.ctrl0
    d.eq_active[scene.index.hold_weld] = 1
    mujoco.mj_forward(scene.mj_model, d)
    return d


def initial_data(scene: Scene, model: mjx.Model | None = None, qpos0=None, ctrl0=None, **make_kwargs) -> mjx.Data:
    """Traceable initial grasp (object welded) for `model` with its own qpos0 and ctrl0
    (defaults: the scene's); a batched model's episodes each start from their own grasp."""
    model = scene.model if model is None else model
    return _mjx().forward(model, welded_grasp(scene, qpos0, ctrl0, **make_kwargs))


def welded_grasp(scene: Scene, qpos0=None, ctrl0=None, **make_kwargs) -> mjx.Data:
    """The initial grasp's state before forward: qpos, servo targets, the weld on."""
    m = scene.mj_model
    qpos0 = jnp.asarray(scene.qpos0 if qpos0 is None else qpos0)
    ctrl0 = jnp.asarray(scene.ctrl0 if ctrl0 is None else ctrl0)
    d = _mjx().make_data(m, impl=scene.cfg.sim.impl, **make_kwargs)
    ctrl = jnp.zeros(m.nu, qpos0.dtype).at[scene.index.actuators].set(ctrl0)
    return d.replace(qpos=qpos0, ctrl=ctrl, eq_active=d.eq_active.at[scene.index.hold_weld].set(True))


@functools.cache
def _jit_forward():
    return jax.jit(_mjx().forward)


def forward(model: mjx.Model, d: mjx.Data) -> mjx.Data:
    """MJX-JAX's mjx.forward, jitted once with the model as an argument: every caller (reset,
    the tests) shares its compile for scenes of one structure (a fresh jax.jit(mjx.forward)
    compiles again: ~8 s on a 2-core CPU). The arrays are committed to this process's device
    first, as make_data commits some of them: a state built with jnp.asarray would otherwise
    lower to another program (13-20 s more)."""
    model, d = jax.device_put((model, d), jax.local_devices()[0])
    return _jit_forward()(model, d)


def _initial_one(scene: Scene) -> mjx.Data:
    """One episode's initial data (MJX-JAX), as initial_data computes it, through one jitted
    mjx.forward for all scenes (compiling it again per call cost ~11 s on a 2-core CPU)."""
    return forward(scene.model, welded_grasp(scene))


def reset(scene: Scene, batch: int | None = None) -> mjx.Data:
    """Initial grasp with the object welded; `batch` adds a leading episode axis."""
    n = 1 if batch is None else batch
    if scene.model is None:
        raise ModelError("reset: sim.impl='mujoco' has no MJX model; use mj_reset (C MuJoCo)")
    if n < 1:
        raise ValueError(f"batch: expected >= 1, got {batch}")
    if scene.cfg.sim.impl == "jax":  # the same state for every episode: copies of one
        one = _initial_one(scene)
        if batch is None:
            return one
        return jax.tree.map(lambda x: jnp.asarray(np.broadcast_to(np.asarray(x), (n, *x.shape))), one)
    # warp: the contact buffer is sized for the whole batch (naconmax)
    kwargs = dict(naconmax=n * scene.cfg.sim.contacts_per_world, njmax=scene.cfg.sim.constraints_per_world)

    def one_w(_):
        return initial_data(scene, **kwargs)

    if batch is None:
        return jax.jit(one_w)(0)
    return jax.jit(jax.vmap(one_w))(jnp.arange(n))


def set_object_fixed(scene: Scene, d: mjx.Data, fixed) -> mjx.Data:
    """Switch the weld that holds the object in the world (traceable `fixed`)."""
    return d.replace(eq_active=d.eq_active.at[..., scene.index.hold_weld].set(fixed))


def set_targets(scene: Scene, d: mjx.Data, z: jax.Array) -> mjx.Data:
    """Servo targets in actuator coordinates (14,) (kinematics.HAND_ACTUATORS order)."""
    return d.replace(ctrl=d.ctrl.at[..., scene.index.actuators].set(z))


def step(scene: Scene, d: mjx.Data, z: jax.Array, model: mjx.Model | None = None) -> mjx.Data:
    """One control cycle: set the servo targets, then `substeps` physics steps.

    `model` lets a caller pass a batched/edited mjx.Model (sweeps over model fields).
    """
    model = scene.model if model is None else model
    d = set_targets(scene, d, z)

    def body(dd, _):
        return _mjx().step(model, dd), None

    d, _ = jax.lax.scan(body, d, None, length=scene.cfg.sim.substeps)
    return d


def open_loop(scene: Scene, d: mjx.Data, zs: jax.Array, fixed: jax.Array) -> mjx.Data:
    """Physics alone, cycle by cycle: the weld switch `fixed[t]`, the servo targets `zs[t]`,
    the substeps (no controller, sensors or scoring)."""

    def cycle(dd, x):
        z, f = x
        return step(scene, set_object_fixed(scene, dd, f), z), None

    return jax.lax.scan(cycle, d, (zs, fixed))[0]


def held_targets(scene: Scene, cycles: int, fixed_cycles: int) -> tuple[jax.Array, jax.Array]:
    """`open_loop`'s inputs for holding still: the grasp's servo targets every cycle, the weld
    on for the first `fixed_cycles` (bench's ceiling, and the tests that share its program)."""
    return jnp.tile(jnp.asarray(scene.ctrl0), (cycles, 1)), jnp.arange(cycles) < fixed_cycles


def open_loop_program(scene: Scene, own_targets: bool = False):
    """jit(vmap) of `open_loop` over a batch of states, the targets and switches shared:
    bench's physics ceiling and the tests' comparisons with C MuJoCo run this one program
    (one compile for both, through the persistent cache). `own_targets`: each episode its own
    targets (batch, cycles, 14) (bench's replay of a closed loop's)."""
    return jax.jit(jax.vmap(functools.partial(open_loop, scene), in_axes=(0, 0 if own_targets else None, None)))


def object_pose_palm(scene: Scene, d: mjx.Data) -> tuple[jax.Array, jax.Array]:
    """True object position (3,) and quaternion (4,) in the palm frame (no noise)."""
    idx = scene.index
    rot = jnp.asarray(idx.palm_rot.T)
    pos = rot @ (d.xpos[idx.object_body] - jnp.asarray(idx.palm_pos))
    palm_quat = np.zeros(4)
    mujoco.mju_mat2Quat(palm_quat, idx.palm_rot.reshape(-1))
    palm_conj = jnp.asarray(palm_quat * np.array([1, -1, -1, -1]))
    return pos, quat_mul(palm_conj, d.xquat[idx.object_body])
