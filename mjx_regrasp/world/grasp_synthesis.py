"""Grasp synthesis: where to place the object in the palm and where each fingertip first
touches it, for any object of objects.SHAPES. The paper's phase 1 assumes the grasp known;
this is the experimenter's set-up, computed from the object as the experimenter placed it,
and nothing of it reaches the controller beyond what the paper gives it (the initial joint
targets, through the physics).

A grasp is four contact directions in the grasp plane (azimuths about the palm y axis,
`grasp.azimuth_rad`) and the object's centre in the palm frame (`grasp.object_pos_palm_m`).
Every candidate must satisfy, at the touching configuration:

  closure   every three-finger passive set can hold the object with the force planner's
            forces (the plan the controller makes, controller.force_plan: towards the set's
            contact centroid, or its friction plan) inside `grasp.cone_fraction` of the
            friction cone's half angle atan(object.friction), and its grasp matrix is far
            from singular (sigma_min >= grasp.min_sigma). Translation-invariant: checked
            once per azimuth pattern.
  reach     the IK puts every fingertip centre on its target within grasp.ik_tolerance_m,
  margin    every actuator coordinate `grasp.joint_margin` of its range inside its limits,
  clearance every other hand geom (links, palm) grasp.link_clearance_m from the object.

And one preference, where the gait returns each finger after it is carried (gait.reposition):
  carry     the IK of the contacts turned `grasp.carry_rad` either way about the turn axis
            (the object's x axis, through its centre) keeps every actuator coordinate
            grasp.joint_margin inside its limits. The passive fingers carry every MOVE as
            such a rigid turn; a grasp that reaches only its touching configuration puts a
            joint on its limit within a few degrees of one sign (the 5 cm sphere's seed:
            the ring finger's knuckle at -4 deg, and the object is lost at -8 deg steps).
            The carry margin is the smallest of the two; a placement short of it is kept as
            a fallback while CARRY_PATTERNS more patterns are searched, and the best
            fallback is taken where none reaches it: the preference never refuses an object.

Search (deterministic): azimuth patterns of the seed cross (thumb opposite the middle finger,
fore and ring fingers at +-spread) turned by an offset, nearest to the seed first; for the
first pattern that passes closure, a grid of centres around the seed centre, all solved in
one batched IK; among those with reach and margin, clearance is checked in order of the
largest joint margin. The seed (the hand-tuned grasp of the 5 cm sphere) is taken as it is
where it passes. Explicit grasp values are used as given (and checked): an explicit centre
fixes the centre, explicit azimuths fix the pattern. Where nothing passes, one GraspError
names the constraint that failed at the best candidate and by how much.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from scipy.spatial import cKDTree

from mjx_regrasp.config import FINGERS, Config, ConfigError
from mjx_regrasp.controller import force_planner, grasp_quality, kinematics
from mjx_regrasp.controller.spatial import quat_to_mat
from mjx_regrasp.world import objects

# the hand-tuned grasp of the 5 cm sphere (the paper's object): where the finger links clear
# it by 2.4 mm; a cross on the horizontal great circle, thumb opposite the middle finger,
# fore and ring fingers at +-75 deg
SEED_CENTRE_M = (0.01, -0.04, 0.126)
SEED_SPREAD_RAD = math.radians(75.0)
SEED_QUAT = (0.5, 0.5, 0.5, 0.5)  # object x along palm y: the turn is in the grasp plane
TURNS_RAD = tuple(math.radians(a) for a in (0, 90, 45, -45))  # about palm y, tried in this order
SPREADS_RAD = tuple(math.radians(a) for a in (75, 65, 85, 55))
OFFSETS_RAD = tuple(math.radians(a) for a in (0, 10, -10, 20, -20))
# contacts on a circle tilted out of the grasp plane (towards +y: the palm); a large object
# is held ahead of its equator
ELEVATIONS_RAD = tuple(math.radians(a) for a in (0, 15, 25, 35, -15))
# a second pass, after every first-pass pattern of an orientation (where none of them holds,
# or in the carry preference's search): wider and narrower crosses, turned further and tilted
# less (a slippery object's forces must lie closer to its normals)
MORE_SPREADS_RAD = tuple(math.radians(a) for a in (95, 45))
MORE_OFFSETS_RAD = tuple(math.radians(a) for a in (30, -30))
MORE_ELEVATIONS_RAD = tuple(math.radians(a) for a in (8, -8))
# a third pass, after both passes of every orientation, so that an object the first two
# passes grasp keeps its grasp: the spreads and offsets between theirs (the 5 cm sphere at
# friction 0.46 passes at spread 90 deg, 0.78 of its cone, but not at 85 or 95 deg, 0.89; at
# 0.43 at spread 90 deg and offset -30 deg)
FINER_SPREADS_RAD = tuple(math.radians(a) for a in (80, 90, 100))
FINER_OFFSETS_RAD = tuple(math.radians(a) for a in (5, -5, 15, -15))
# the centre grid about the seed, palm frame: x across the palm, y (negative: away from it),
# z along the fingers; offsets from the seed, m (a larger object sits further out)
GRID_M = (np.arange(-12, 13, 4) * 1e-3, np.arange(-36, 9, 4) * 1e-3, np.arange(-12, 21, 4) * 1e-3)
# reachability map: each finger's tip centres over a grid of its actuator coordinates kept
# grasp.joint_margin inside their limits; a grid centre whose targets are all within
# MAP_RADIUS_M of a sample goes on to the IK
MAP_STEPS = {3: 24, 5: 8}  # grid steps per actuator, by the finger's number of actuators
MAP_RADIUS_M = 4e-3
SCREEN_BATCH = 128  # placements solved by the short IK per candidate (padded: one compile)
TOUCH_DEPTH_M = 2e-4  # "touching" sits this far inside the surface, so every contact exists at reset
IK_ITERATIONS = 300  # the full solve (as the initial grasp has always been solved)
# the grid is screened with a short solve, then the best FINAL_BATCH are solved in full
SCREEN_ITERATIONS = 60
SCREEN_MISS_M = 1e-3
SCREEN_MARGIN_SLACK = 0.02
SCREEN_GAP_SLACK_M = 5e-4
FINAL_BATCH = 16
# patterns searched for a placement with the carry margin after the first that has every
# constraint but it (each costs about three IK screens)
CARRY_PATTERNS = 8


class GraspError(ConfigError):
    """No grasp satisfies the constraints (the message names the one that failed, by how much)."""


@dataclasses.dataclass(frozen=True)
class Grasp:
    """The synthesised (or given and checked) initial grasp."""

    object_pos_palm_m: np.ndarray  # (3,)
    object_quat_palm: np.ndarray  # (4,) palm <- object
    azimuth_rad: np.ndarray  # (4,) FINGERS order
    z_touch: np.ndarray  # (14,) actuator coordinates touching the object
    z_press: np.ndarray  # (14,) the servo targets pressing grasp.squeeze_m in
    contacts_palm_m: np.ndarray  # (4, 3) surface points
    normals_palm: np.ndarray  # (4, 3) outward unit normals
    margins: dict  # the constraints' values at the result (for reports and tests)


def directions(azimuth_rad, elevation_rad: float = 0.0) -> np.ndarray:
    """Unit vectors (4, 3), palm frame: angles about palm y from +z towards +x, tilted by
    `elevation_rad` towards +y (the palm) out of the grasp plane."""
    az = np.asarray(azimuth_rad, float)
    ce, se = math.cos(elevation_rad), math.sin(elevation_rad)
    return np.stack([ce * np.sin(az), np.full_like(az, se), ce * np.cos(az)], -1)


def pattern(spread_rad: float, offset_rad: float) -> np.ndarray:
    """The cross (th, ff, mf, rf) = (pi, +spread, 0, -spread), turned by offset."""
    return np.array([math.pi, spread_rad, 0.0, -spread_rad]) + offset_rad


def contacts(cfg: Config, azimuth_rad, quat, elevation_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Surface points relative to the object centre and outward normals (4, 3), palm frame,
    along the azimuth directions, for the object at orientation `quat` (palm <- object)."""
    rot = _rotation(quat)
    p, n = objects.surface(cfg.object, directions(azimuth_rad, elevation_rad) @ rot)
    return p @ rot.T, n @ rot.T


def _rotation(quat) -> np.ndarray:
    """The rotation matrix of a quaternion (normalised here), read-only, as quat_to_mat gives
    it at JAX's current precision: the search asks for the same few orientations thousands of
    times, and each JAX dispatch costs milliseconds."""
    return _cached_rotation(tuple(np.asarray(quat, float)), jax.config.jax_enable_x64)


@functools.lru_cache(maxsize=256)
def _cached_rotation(quat: tuple[float, ...], x64: bool) -> np.ndarray:
    q = np.asarray(quat)
    rot = np.asarray(quat_to_mat(jnp.asarray(q / np.linalg.norm(q))), float)
    rot.flags.writeable = False
    return rot


def set_closure(cfg: Config, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per three-finger set (set i: all but finger i, FINGERS order): the worst of the force
    planner's forces (its own plan, as the controller makes it) by angle from the inward
    normal, as a fraction of the cone half angle; and the set's sigma_min."""
    c = cfg.controller
    cosang, sig = _set_closure(jnp.asarray(points), jnp.asarray(normals), c.char_length_m, c.friction_plan_min_share,
                               c.friction_plan_sharpness, c.force_plan == "friction")
    worst = np.arccos(np.clip(np.asarray(cosang, np.float64), -1.0, 1.0)).max(axis=1)
    return worst / math.atan(cfg.object.friction), np.asarray(sig)


def closure(cfg: Config, points: np.ndarray, normals: np.ndarray) -> dict:
    """Over every three-finger set (set_closure): the worst cone fraction and the smallest
    sigma_min."""
    fraction, sig = set_closure(cfg, points, normals)
    return {"cone_fraction": float(fraction.max()), "sigma_min": float(np.min(sig))}


@functools.partial(jax.jit, static_argnums=5)
def _set_closure(points, normals, char_length_m, min_share, sharpness, friction: bool):
    """Per set (one finger left out): the cosine of each passive force's angle from the inward
    normal (the left-out finger's entry is 1), and the set's sigma_min. `friction`: the
    controller's friction plan (controller.force_plan), else the centroid plan."""
    def one(passive):
        plan = (force_planner.friction_plan(points, -normals, passive, 1.0, 0.0, min_share, sharpness) if friction
                else force_planner.plan(points, -normals, passive, 1.0, 0.0))
        cosang = jnp.einsum("fi,fi->f", plan.direction, -normals)
        return jnp.where(passive, cosang, 1.0), grasp_quality.sigma_min(points, passive, char_length_m)

    return jax.vmap(one)(~jnp.eye(points.shape[0], dtype=bool))


def tip_targets(kin: kinematics.HandKinematics, centre: np.ndarray, points: np.ndarray, normals: np.ndarray,
                depth_m: float) -> np.ndarray:
    """Fingertip-centre targets (..., 4, 3): the tip sphere touching each point, `depth_m` in."""
    r = np.asarray(kin.tip_radius_m)[:, None]
    return np.asarray(centre)[..., None, :] + points + (r - depth_m) * normals


@functools.partial(jax.jit, static_argnums=3)
def _solve_batch(kin, targets, z0, iterations):
    return jax.vmap(lambda t: kinematics.solve_tip_positions(kin, t, z0, iterations))(targets)


_solve_one = jax.jit(kinematics.solve_tip_positions)


def reach_map(kin: kinematics.HandKinematics, margin: float) -> list[cKDTree]:
    """Per finger, a KD-tree of its tip centres over a grid of its own actuator coordinates
    within `margin` of their ranges (the others at mid-range; fingers do not share joints)."""
    lo, hi = np.asarray(kin.ctrl_lower), np.asarray(kin.ctrl_upper)
    mask = np.asarray(kin.act_mask)
    trees = []
    for f in range(len(FINGERS)):
        acts = np.flatnonzero(mask[f])
        axes = [np.linspace(lo[a] + margin * (hi[a] - lo[a]), hi[a] - margin * (hi[a] - lo[a]), MAP_STEPS[len(acts)])
                for a in acts]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(acts))
        z = np.tile(0.5 * (lo + hi), (len(grid), 1))
        z[:, acts] = grid
        trees.append(cKDTree(np.asarray(_tips_batch(kin, jnp.asarray(z)))[:, f]))
    return trees


@jax.jit
def _tips_batch(kin, z):
    return jax.vmap(lambda zz: kinematics.tip_centres(kin, kinematics.joints_from_ctrl(kin, zz)))(z)


def reach(kin: kinematics.HandKinematics, targets: np.ndarray,
          iterations: int = IK_ITERATIONS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched IK: actuator coordinates (n, 14), worst tip miss (n,), m, and the smallest
    distance of any actuator coordinate to its limits as a fraction of its range (n,)."""
    z0 = 0.5 * (kin.ctrl_lower + kin.ctrl_upper)
    z = _solve_batch(kin, jnp.asarray(targets), z0, iterations)
    miss = np.linalg.norm(np.asarray(_tips_batch(kin, z)) - targets, axis=-1).max(-1)
    lo, hi = np.asarray(kin.ctrl_lower), np.asarray(kin.ctrl_upper)
    frac = (np.asarray(z) - lo) / (hi - lo)
    return np.asarray(z, np.float64), miss, np.minimum(frac, 1.0 - frac).min(-1)


def carried(points: np.ndarray, normals: np.ndarray, quat, turn_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Contacts (relative to the object centre) and normals (..., 4, 3), palm frame, after the
    object at `quat` (palm <- object) turns rigidly by `turn_rad` about its x axis."""
    axis = _rotation(quat)[:, 0]
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    rot = np.eye(3) + math.sin(turn_rad) * k + (1.0 - math.cos(turn_rad)) * (k @ k)  # Rodrigues
    return points @ rot.T, normals @ rot.T


def carry_margin(kin: kinematics.HandKinematics, centres: np.ndarray, points: np.ndarray, normals: np.ndarray,
                 quat, turn_rad: float, iterations: int = IK_ITERATIONS, batch: int = 1) -> np.ndarray:
    """Per placement (n centres), the smallest joint margin (fraction of a range) of the IK
    that carries the contacts `turn_rad` either way, 0 where a turned contact stays out of
    reach by more than SCREEN_MISS_M; inf where turn_rad is 0 (no preference). The solves
    are padded to `batch` placements (the shapes the search compiles already)."""
    n = len(centres)
    out = np.full(n, np.inf)
    if turn_rad == 0.0 or n == 0:
        return out
    pick = np.resize(np.arange(n), max(n, batch))
    for sign in (-1.0, 1.0):
        pts, nrm = carried(points, normals, quat, sign * turn_rad)
        _, miss, margin = reach(kin, tip_targets(kin, centres[pick], pts, nrm, TOUCH_DEPTH_M), iterations)
        out = np.minimum(out, np.where(miss[:n] <= SCREEN_MISS_M, margin[:n], 0.0))
    return out


def object_qpos(palm_pos, palm_rot, centre_palm, quat_palm) -> np.ndarray:
    """The object's world pose as a free-joint qpos (7,) for a centre and orientation given in
    the palm frame (scene.build_mj_model places the body with it too)."""
    pq = np.zeros(4)
    mujoco.mju_mat2Quat(pq, np.asarray(palm_rot).reshape(-1))
    q = np.asarray(quat_palm, float)
    wq = np.zeros(4)
    mujoco.mju_mulQuat(wq, pq, q / np.linalg.norm(q))
    return np.concatenate([palm_pos + palm_rot @ np.asarray(centre_palm), wq])


def link_clearances(m: mujoco.MjModel, qpos: np.ndarray, object_geom: int, tip_geoms) -> dict[str, float]:
    """Signed distance (m) from the object to every hand geom that can touch it, fingertips
    excepted (negative: inside the object). Pairs the model excludes are left out."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    obj_body = m.geom_bodyid[object_geom]
    excluded = {(int(m.exclude_signature[i]) >> 16, int(m.exclude_signature[i]) & 0xFFFF) for i in range(m.nexclude)}
    out = {}
    for g in range(m.ngeom):
        b = m.geom_bodyid[g]
        touches = (m.geom_contype[g] & m.geom_conaffinity[object_geom]) or (
            m.geom_conaffinity[g] & m.geom_contype[object_geom])
        if g == object_geom or g in tip_geoms or not touches or b == 0:
            continue
        if (min(b, obj_body), max(b, obj_body)) in excluded:
            continue
        name = m.geom(g).name or f"{m.body(b).name} (geom {g})"
        out[name] = float(mujoco.mj_geomDistance(m, d, g, object_geom, 0.1, None))
    return out


def _fmt_closure(c: dict, cfg: Config) -> str:
    return (f"planned forces at {c['cone_fraction']:.2f} of the friction cone (grasp.cone_fraction "
            f"{cfg.grasp.cone_fraction}), sigma_min {c['sigma_min']:.3f} (grasp.min_sigma {cfg.grasp.min_sigma})")


def turned(quat, turn_rad: float) -> np.ndarray:
    """`quat` (palm <- object) turned by `turn_rad` about the palm y axis."""
    q = np.asarray(quat, float) / np.linalg.norm(quat)
    ty = np.array([math.cos(turn_rad / 2), 0.0, math.sin(turn_rad / 2), 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, ty, q)
    return out


class _Candidates:
    """The (orientation, azimuths, points, normals, closure) of every (turn, pattern) that
    passes closure, seed-nearest first, computed as they are asked for: the common case (the
    seed passes) uses the first alone, and evaluating all 400 first-pass patterns up front cost 4-5 s of
    host time per synthesis (2-core CPU). `best` is the closest miss seen so far (for the
    error where none passes)."""

    def __init__(self, cfg: Config):
        g = cfg.grasp
        self.cfg, self.best = cfg, None
        self.quats = [np.asarray(g.object_quat_palm, float) / np.linalg.norm(g.object_quat_palm)] \
            if g.object_quat_palm else [turned(SEED_QUAT, t) for t in TURNS_RAD]
        if g.azimuth_rad:
            self.passes = [[(np.asarray(g.azimuth_rad, float), 0.0)]]
        else:
            def nearest_first(combos):
                return sorted(combos, key=lambda c: (abs(c[0] - SEED_SPREAD_RAD) + abs(c[1]) + abs(c[2]), c))

            elevations = ELEVATIONS_RAD + MORE_ELEVATIONS_RAD
            first = nearest_first(itertools.product(SPREADS_RAD, OFFSETS_RAD, ELEVATIONS_RAD))
            wider = itertools.product(SPREADS_RAD + MORE_SPREADS_RAD, OFFSETS_RAD + MORE_OFFSETS_RAD, elevations)
            second = nearest_first(set(wider) - set(first))
            finer = itertools.product(SPREADS_RAD + MORE_SPREADS_RAD + FINER_SPREADS_RAD,
                                      OFFSETS_RAD + MORE_OFFSETS_RAD + FINER_OFFSETS_RAD, elevations)
            third = nearest_first(set(finer) - set(first) - set(second))
            # per pass, every orientation in turn
            self.passes = [[(pattern(s, o), e) for s, o, e in p] for p in (first + second, third)]

    def __iter__(self):
        g = self.cfg.grasp
        seen = np.empty((0, 2, len(FINGERS), 3))  # the yielded (points, normals), for the duplicate test
        for k, patterns in enumerate(self.passes):
            for q, (az, el) in itertools.product(self.quats, patterns):
                pts, nrm = contacts(self.cfg, az, q, el)
                c = closure(self.cfg, pts, nrm)
                pair = np.stack([pts, nrm])
                # against every yielded pair in one call (one np.allclose per earlier candidate was
                # thousands of calls in a search that finds none)
                same = bool(np.isclose(pair, seen, atol=1e-7).all(axis=(1, 2, 3)).any())
                if c["cone_fraction"] <= g.cone_fraction and c["sigma_min"] >= g.min_sigma and not same:
                    seen = np.concatenate([seen, pair[None]])
                    yield q, az, pts, nrm, {**c, "elevation_rad": el, "pattern_pass": k}
                elif self.best is None or c["cone_fraction"] < self.best["cone_fraction"]:
                    self.best = c


def synthesize(cfg: Config, m: mujoco.MjModel, kin: kinematics.HandKinematics, hand_qpos_adr: np.ndarray,
               object_qpos_adr: np.ndarray, palm_pos: np.ndarray, palm_rot: np.ndarray) -> Grasp:
    """The initial grasp for cfg's object (see the module docstring); raises GraspError."""
    g = cfg.grasp
    turn = g.carry_rad if cfg.gait.reposition else 0.0  # the paper's gait carries for ever: no preference
    what = f"object.shape={cfg.object.shape!r}, half_extents_m={list(cfg.object.half_extents_m)}"
    search = _Candidates(cfg)
    cands = iter(search)
    first = next(cands, None)
    if first is None:
        raise GraspError(f"grasp: no contact pattern holds {what}: at best {_fmt_closure(search.best, cfg)}")
    seed = np.asarray(g.object_pos_palm_m or SEED_CENTRE_M, float)
    obj_geom = m.geom("object").id
    tips = {m.geom(f"{f}_tip").id for f in FINGERS}

    def clearance(zi, centre, quat):
        qpos = m.qpos0.copy()
        qpos[hand_qpos_adr] = np.asarray(kinematics.joints_from_ctrl(kin, jnp.asarray(zi)))
        qpos[object_qpos_adr] = object_qpos(palm_pos, palm_rot, centre, quat)
        gaps = link_clearances(m, qpos, obj_geom, tips)
        return min(gaps.items(), key=lambda kv: kv[1]) if gaps else ("", np.inf)

    def result(quat, az, pts, nrm, c, centre, z, miss, margin, link, gap, carry):
        z_press = _solve_one(kin, jnp.asarray(tip_targets(kin, centre, pts, nrm, g.squeeze_m)), jnp.asarray(z))
        return Grasp(object_pos_palm_m=np.asarray(centre), object_quat_palm=np.asarray(quat),
                     azimuth_rad=np.asarray(az), z_touch=np.asarray(z), z_press=np.asarray(z_press, np.float64),
                     contacts_palm_m=centre + pts, normals_palm=nrm,
                     margins={**c, "ik_miss_m": float(miss), "joint_margin": float(margin),
                              "link_clearance_m": float(gap), "closest_link": link,
                              "carry_rad": float(turn), "carry_margin": float(carry)})

    # the seed placement of the first candidate alone: the common case costs one IK solve
    # (an explicit centre is taken as given: no carry search)
    best, patterns_left = None, CARRY_PATTERNS  # the best placement short of the carry margin, and how long to look on
    quat, az, pts, nrm, c = first
    z, miss, margin = reach(kin, tip_targets(kin, seed[None], pts, nrm, TOUCH_DEPTH_M))
    if miss[0] <= g.ik_tolerance_m and margin[0] >= g.joint_margin:
        link, gap = clearance(z[0], seed, quat)
        if gap >= g.link_clearance_m or g.object_pos_palm_m:
            if gap < g.link_clearance_m:
                raise GraspError(f"grasp: at grasp.object_pos_palm_m {list(g.object_pos_palm_m)} link {link} is "
                                 f"{gap * 1e3:.2f} mm from {what} (grasp.link_clearance_m "
                                 f"{g.link_clearance_m * 1e3:.2f} mm)")
            carry = carry_margin(kin, seed[None], pts, nrm, quat, turn)[0]
            args = (quat, az, pts, nrm, c, seed, z[0], miss[0], margin[0], link, gap, carry)
            if carry >= g.joint_margin or g.object_pos_palm_m:
                return result(*args)
            best = args
    if g.object_pos_palm_m:
        centres = seed[None]
    else:
        offs = np.stack(np.meshgrid(*GRID_M, indexing="ij"), -1).reshape(-1, 3)
        centres = seed + offs[np.argsort(np.linalg.norm(offs, axis=-1), kind="stable")]
        trees = reach_map(kin, g.joint_margin)
    fails = {"miss": (np.inf, ""), "margin": -np.inf, "gap": (-np.inf, "")}
    # every (turn, pattern) pair that passes closure (1176 in the first two passes, 2772 in all):
    # the 7 cm sphere's first placement with clearance comes after 32 of them (elevation 25
    # deg). The carry preference looks on within the pass of its fallback, not into the next
    for quat, az, pts, nrm, c in itertools.chain([first], cands):
        if best is not None and (patterns_left == 0 or c["pattern_pass"] > best[4]["pattern_pass"]):
            break
        targets = tip_targets(kin, centres, pts, nrm, TOUCH_DEPTH_M)
        if len(centres) > 1:
            near = np.stack([trees[f].query(targets[:, f])[0] for f in range(len(FINGERS))], -1)  # (n, 4)
            keep = np.flatnonzero(near.max(-1) <= MAP_RADIUS_M)
            if len(keep) == 0:
                i = int(np.argmin(near.max(-1)))
                if near[i].max() < fails["miss"][0]:
                    fails["miss"] = (near[i].max(), FINGERS[int(np.argmax(near[i]))])
                continue
            keep = keep[:SCREEN_BATCH]  # nearest the seed first (the grid's order), not the most reachable
            pick = np.resize(keep, SCREEN_BATCH)
            z, miss, margin = reach(kin, targets[pick], SCREEN_ITERATIONS)
            z, miss, margin, sub = z[:len(keep)], miss[:len(keep)], margin[:len(keep)], keep
        else:
            z, miss, margin = reach(kin, targets)
            sub = np.arange(1)
        if best is not None:  # a screened pattern after the first fallback
            patterns_left -= 1
        sub_targets, sub_centres = targets[sub], centres[sub]
        screened = np.flatnonzero((miss <= SCREEN_MISS_M) & (margin >= g.joint_margin - SCREEN_MARGIN_SLACK))
        if len(screened) == 0:
            close = miss <= SCREEN_MISS_M
            if close.any():
                fails["margin"] = max(fails["margin"], float(margin[close].max()))
            else:
                i = int(np.argmin(miss))
                tips_i = np.asarray(_tips_batch(kin, jnp.asarray(z[i:i + 1])))[0]
                fails["miss"] = min(fails["miss"], (float(miss[i]), FINGERS[int(np.argmax(
                    np.linalg.norm(tips_i - sub_targets[i], axis=-1)))]))
            continue
        # the carried placements first (any carry margin past grasp.joint_margin alike), then by the touch margin
        shape = (SCREEN_ITERATIONS, SCREEN_BATCH) if len(centres) > 1 else (IK_ITERATIONS, 1)
        carry = np.minimum(carry_margin(kin, sub_centres[screened], pts, nrm, quat, turn, *shape), g.joint_margin)
        screened = screened[np.lexsort((-margin[screened], -carry))]
        # clearance on the host for every screened placement (cheap), then the clear ones in full
        gaps = [clearance(z[i], sub_centres[i], quat) for i in screened]
        clear = [i for i, (_, gap) in zip(screened, gaps) if gap >= g.link_clearance_m - SCREEN_GAP_SLACK_M]
        if not clear:
            j = int(np.argmax([gap for _, gap in gaps]))
            fails["gap"] = max(fails["gap"], (gaps[j][1], gaps[j][0]))
            continue
        pick = np.resize(np.asarray(clear[:FINAL_BATCH], int), FINAL_BATCH)
        z, miss, margin = reach(kin, sub_targets[pick])
        n = min(len(clear), FINAL_BATCH)
        carry = carry_margin(kin, sub_centres[pick[:n]], pts, nrm, quat, turn, IK_ITERATIONS, FINAL_BATCH)
        for k in range(n):
            if miss[k] > g.ik_tolerance_m:
                fails["miss"] = min(fails["miss"], (float(miss[k]), "(after the full solve)"))
                continue
            if margin[k] < g.joint_margin:
                fails["margin"] = max(fails["margin"], float(margin[k]))
                continue
            link, gap = clearance(z[k], sub_centres[pick[k]], quat)
            if gap < g.link_clearance_m:
                fails["gap"] = max(fails["gap"], (gap, link))
                continue
            args = (quat, az, pts, nrm, c, sub_centres[pick[k]], z[k], miss[k], margin[k], link, gap, carry[k])
            if carry[k] >= g.joint_margin:
                return result(*args)
            if best is None or carry[k] > best[-1]:
                best = args
    if best is not None:
        return result(*best)
    if np.isfinite(fails["gap"][0]):
        gap, link = fails["gap"]
        raise GraspError(f"grasp: every reachable placement of {what} brings a link too close: at best {link} is "
                         f"{gap * 1e3:.2f} mm from the object (grasp.link_clearance_m "
                         f"{g.link_clearance_m * 1e3:.2f} mm)")
    if np.isfinite(fails["margin"]):
        raise GraspError(f"grasp: every placement of {what} that reaches puts a joint near its limit: at best "
                         f"{fails['margin']:.3f} of its range inside (grasp.joint_margin {g.joint_margin})")
    miss, finger = fails["miss"]
    raise GraspError(f"grasp: no placement of {what} lets every fingertip reach its point: at best finger "
                     f"{finger} misses by {miss * 1e3:.2f} mm (grasp.ik_tolerance_m {g.ik_tolerance_m * 1e3:.2f} mm)")
