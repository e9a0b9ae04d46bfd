"""The config's schema: one frozen dataclass per section, every field typed, ranged and
documented where it is declared, and which fields are traced.

Traced fields (`field(..., traced=True)`) are the one source of truth for what enters the
compiled episode program as an input array rather than a constant: `params.from_config`
builds the params pytrees from them and a sweep groups its points by every other key
(`is_traced`). A traced string field (a choice) enters as its index in `choices`.

Nothing here imports JAX: loading a config starts no backend; `sim.impl = "auto"` is
resolved at the run boundary (`world.scene.resolve_impl`).
"""

from __future__ import annotations

import dataclasses
import math
import typing

from mjx_regrasp.config.validation import ConfigError, Section
from mjx_regrasp.config.validation import field as _field

FINGERS = ("th", "ff", "mf", "rf")  # the paper's T, F, M, R
# the longest vision delay: the sensors' frame buffer and the filter's history hold this many
# cycles and one, so the delay itself is traced (any latency, one compiled program)
MAX_VISION_LATENCY_CYCLES = 50


@dataclasses.dataclass(frozen=True)
class SimConfig(Section):
    _key = "sim"
    impl: str = _field("auto", choices=("auto", "jax", "warp", "mujoco"),
                       doc="physics: MJX's jax or warp backend, or C MuJoCo on all host cores (the controller "
                           "stays batched JAX); auto = the fastest present (world.scene.fastest_impl), "
                           "resolved where a run starts")
    timestep_s: float = _field(0.002, 1e-4, 0.01, doc="physics step")
    substeps: int = _field(5, 1, 100, doc="physics steps per control cycle")
    solver_iterations: int = _field(20, 1, 200)
    ls_iterations: int = _field(10, 1, 100)
    cone: str = _field("elliptic", choices=("elliptic", "pyramidal"), doc="friction cone (MuJoCo option)")
    impratio: float = _field(100.0, 1.0, 100.0, doc="frictional-to-normal impedance ratio (MuJoCo option); 100: a "
                                                    "contact below its friction limit creeps a tenth as much as at "
                                                    "10 (docs/results.md)")
    contacts_per_world: int = _field(24, 1, 512, doc="warp: contact slots per episode")
    constraints_per_world: int = _field(192, 1, 4096, doc="warp: constraint rows per episode")
    cpu_opt_level: int = _field(1, 0, 3, doc="LLVM optimisation level of XLA's CPU backend for an episode's "
                                              "programs (XLA's own default: 3); not used on a GPU. 1 compiles "
                                              "them 19-28 % faster; C MuJoCo's controller then runs as fast, "
                                              "MJX-JAX's physics 10 % slower (3 for long MJX-JAX CPU runs)")

    @property
    def control_dt_s(self) -> float:
        return self.timestep_s * self.substeps



@dataclasses.dataclass(frozen=True)
class ObjectConfig(Section):
    """The unknown object (objects.py): only the experiment's set-up sees these values,
    never the controller. Sizes are half extents along the object's axes: a sphere uses
    the first (its radius); an ellipsoid all three (semi-axes); a capsule and a cylinder
    the first as radius and the third as half length end to end (the second is unused);
    the egg (a convex mesh) the first two as the half widths of its widest cross-section
    and the third as its half length, blunt end at +z."""

    _key = "object"
    shape: str = _field("sphere", choices=("sphere", "ellipsoid", "capsule", "cylinder", "egg"))
    half_extents_m: tuple[float, float, float] = _field((0.025, 0.025, 0.025), 0.005, 0.05,
                                                        doc="the paper: a 5 cm sphere")
    mass_kg: float = _field(0.05, 0.001, 0.5)
    friction: float = _field(1.0, 0.05, 3.0, doc="sliding friction coefficient")
    torsional_friction_m: float = _field(0.005, 0.0, 0.05)
    rolling_friction_m: float = _field(1e-4, 0.0, 0.01)

    def validate(self):
        hx, _, hz = self.half_extents_m
        if self.shape == "capsule" and hz <= hx:
            raise ConfigError(f"object.half_extents_m: a capsule's half length (third, {hz}) must be more than "
                              f"its radius (first, {hx}): its straight part is their difference (for equal "
                              f"values use object.shape = 'sphere')")

    @property
    def radius_m(self) -> float:
        """The sphere's radius (the first half extent)."""
        return self.half_extents_m[0]


@dataclasses.dataclass(frozen=True)
class GraspConfig(Section):
    """Where the object starts and where each fingertip first touches it (paper: known).

    By default both are found by grasp synthesis (grasp_synthesis.py) from the object as
    the experimenter placed it; an explicit `object_pos_palm_m` and/or `azimuth_rad` is
    used as given (and checked)."""

    _key = "grasp"
    # [] = synthesised. The synthesis starts from grasp_synthesis.SEED_* (the hand-tuned
    # grasp of the 5 cm sphere) and keeps it where every constraint holds.
    object_pos_palm_m: tuple[float, ...] = _field((), -0.2, 0.2, doc="object centre in the palm frame; "
                                                  "[] = found by grasp synthesis")
    # contact directions from the object centre, as angles about the palm y axis from +z
    # towards +x, in FINGERS order (th, ff, mf, rf); [] = found by grasp synthesis
    azimuth_rad: tuple[float, ...] = _field((), -7.0, 7.0, doc="[] = found by grasp synthesis")
    # the object's frame in the palm frame at the start; [] = grasp synthesis turns the seed
    # orientation (x along palm y, so the paper's "rotate about the object's x axis" turns
    # the object in the grasp plane) about that axis as it needs
    object_quat_palm: tuple[float, ...] = _field((), -1.0, 1.0, doc="[] = found by grasp synthesis")
    squeeze_m: float = _field(0.002, 0.0, 0.01, doc="servo target inside the surface: the initial grip")
    ik_tolerance_m: float = _field(1e-4, 1e-7, 1e-2, doc="grasp solution must reach its points this well")
    link_clearance_m: float = _field(0.001, -1.0, 0.05, doc="every finger link but the tips must clear "
                                     "the object by this at the initial grasp (only the tips sense contact); "
                                     "negative: links may be inside it by that much")
    joint_margin: float = _field(0.05, 0.0, 0.4, doc="every joint this fraction of its range inside its limits "
                                 "at the initial grasp")
    carry_rad: float = _field(0.14, 0.0, 0.5, doc="where the gait returns the fingers (gait.reposition), grasp "
                              "synthesis prefers a grasp whose contacts turned this far either way about the turn "
                              "axis stay in reach with every joint grasp.joint_margin inside its limits (0: none)")
    cone_fraction: float = _field(0.85, 0.05, 1.0, doc="every passive set's planned forces (towards its contact "
                                  "centroid) within this fraction of the friction cone's half angle")
    min_sigma: float = _field(0.05, 0.0, 10.0, doc="every passive set's smallest grasp-matrix singular value "
                              "(grasp_quality.sigma_min) at least this: no near-degenerate set")

    def validate(self):
        if len(self.object_pos_palm_m) not in (0, 3):
            raise ConfigError(f"grasp.object_pos_palm_m: expected [] or 3 values, got {len(self.object_pos_palm_m)}")
        if len(self.object_quat_palm) not in (0, 4) or (self.object_quat_palm and not any(self.object_quat_palm)):
            raise ConfigError(f"grasp.object_quat_palm: expected [] or a non-zero quaternion of 4 values, "
                              f"got {list(self.object_quat_palm)}")
        if len(self.azimuth_rad) not in (0, len(FINGERS)):
            raise ConfigError(f"grasp.azimuth_rad: expected [] or {len(FINGERS)} values, got {len(self.azimuth_rad)}")


@dataclasses.dataclass(frozen=True)
class NoiseConfig(Section):
    """The sensing a real hand has (sensors.py): white Gaussian noise (the paper: 0.3 cm on
    contact positions, 0.1 N on forces), constant per-episode calibration biases (the paper's
    "systematic deviations"), and a vision pose that arrives at its own rate and latency.

    A bias's magnitude is set here; its direction (pose and tactile offsets: a uniform random
    unit vector) or sign (each joint: +-) is drawn once per episode from the episode key."""

    _key = "noise"
    contact_pos_std_m: float = _field(0.003, 0.0, 0.05, traced=True)
    force_std_n: float = _field(0.1, 0.0, 5.0, traced=True)
    object_pos_std_m: float = _field(0.0, 0.0, 0.05, traced=True, doc="white noise of the vision position")
    object_rot_std_rad: float = _field(0.0, 0.0, 0.5, traced=True, doc="white noise of the vision orientation")
    joint_angle_std_rad: float = _field(0.0, 0.0, 0.2, traced=True)
    touch_threshold_n: float = _field(0.2, 0.0, 1.0, traced=True,
                                      doc="a contact is reported when the MEASURED normal force (noise "
                                          "included) exceeds this; 2 sigma of the default force noise")
    object_pos_bias_m: float = _field(0.0, 0.0, 0.05, traced=True, doc="constant offset of the vision position")
    object_rot_bias_rad: float = _field(0.0, 0.0, 0.5, traced=True,
                                        doc="constant offset of the vision orientation (body frame)")
    joint_angle_bias_rad: float = _field(0.0, 0.0, 0.2, traced=True, doc="constant offset of every encoder")
    contact_pos_bias_m: float = _field(0.0, 0.0, 0.02, traced=True,
                                       doc="constant offset of each tactile position, fingertip frame")
    vision_rate_hz: float = _field(1000.0, 0.0, 1e4, lo_open=True, traced=True,
                                   doc="vision frames per second; at or above the control rate: every cycle")
    vision_latency_cycles: int = _field(0, 0, MAX_VISION_LATENCY_CYCLES, traced=True,
                                        doc="control cycles from a frame's capture to its delivery")


@dataclasses.dataclass(frozen=True)
class EstimatorConfig(Section):
    """Object-state estimation (estimation.py): an error-state Kalman filter on the object's
    position and rotation vector, predicted by the rigid motion of the passive contacts and
    corrected by the (noisy, late) vision pose. The std's are the filter's model of its
    inputs, per control cycle for the prediction."""

    _key = "estimator"
    enabled: bool = _field(True, doc="false: the controller uses the latest vision frame as it is")
    vision_latency_cycles: int = _field(-1, -1, MAX_VISION_LATENCY_CYCLES, traced=True,
                                        doc="the vision delay the filter is built for, in control "
                                        "cycles (the controller's own assumption; -1: the sensors' actual "
                                        "noise.vision_latency_cycles, as a calibrated robot knows it)")
    odometry: str = _field("rolling", choices=("contacts", "tips", "rolling", "none"),
                           doc="prediction: rigid motion of the passive contact points (FK + tactile), of the "
                               "passive fingertip centres (FK), the object rolled without slip by the fingertips "
                               "(FK + tactile contact points), or none (constant pose)")
    learn_vision_noise: bool = _field(True, doc="measure the vision noise from the frames while the fixture "
                                      "holds the object (else use vision_*_std)")
    vision_pos_std_m: float = _field(0.001, 0.0, 0.1, lo_open=True, traced=True,
                                     doc="the vision noise assumed before (or without) measuring it")
    vision_rot_std_rad: float = _field(0.01, 0.0, 1.0, lo_open=True, traced=True)
    vision_pos_std_min_m: float = _field(1e-5, 0.0, 0.1, lo_open=True, traced=True,
                                         doc="floor of the measured vision noise")
    vision_rot_std_min_rad: float = _field(1e-4, 0.0, 1.0, lo_open=True, traced=True)
    odom_pos_std_m: float = _field(3e-6, 0.0, 0.01, lo_open=True, traced=True, doc="per cycle")
    odom_rot_std_rad: float = _field(3e-5, 0.0, 0.1, lo_open=True, traced=True, doc="per cycle")
    odom_scale_std: float = _field(0.0, 0.0, 10.0, traced=True,
                                   doc="initial std of the creep factors k (per palm axis; this and "
                                       "odom_scale_walk_std 0: k stays 0, the rolling model's turn as it is)")
    odom_scale_walk_std: float = _field(0.0, 0.0, 1.0, traced=True, doc="random walk of k per cycle")
    drift_pos_std_m: float = _field(0.0, 0.0, 1e-3, traced=True,
                                    doc="prior std of the object's slip on the grasp, per cycle (all four drift "
                                        "std's 0: no drift state)")
    drift_rot_std_rad: float = _field(0.0, 0.0, 0.01, traced=True,
                                      doc="prior std of the object's turn on the grasp, per cycle")
    drift_pos_walk_std_m: float = _field(0.0, 0.0, 1e-3, traced=True, doc="random walk of the slip rate per cycle")
    drift_rot_walk_std_rad: float = _field(0.0, 0.0, 0.01, traced=True, doc="random walk of the turn rate per cycle")
    gate_sigma: float = _field(0.0, 0.0, 100.0, traced=True,
                               doc="drop a vision frame whose innovation exceeds this many sigma (0: never)")


@dataclasses.dataclass(frozen=True)
class HoldConfig(Section):
    """The main job of the simulation core: grasp, release, hold with fixed servo targets."""

    _key = "hold"
    batch: int = _field(8, 1, 1_000_000)
    fixed_cycles: int = _field(20, 0, 100_000, doc="control cycles with the object welded")
    hold_cycles: int = _field(50, 1, 100_000, doc="control cycles after release")
    seed: int = _field(0, 0, 2**31 - 1)
    drop_distance_m: float = _field(0.02, 1e-4, 1.0, doc="object moved this far after release: dropped")


@dataclasses.dataclass(frozen=True)
class ControllerConfig(Section):
    """Local manipulation controller: force plan, PI force, P position, DLS IK, filters."""

    _key = "controller"
    grip_force_n: float = _field(2.0, 0.1, 5.0, traced=True, doc="mean planned force of the passive fingers")
    touch_force_n: float = _field(0.1, 0.0, 1.0, traced=True, doc="the exploring finger's normal force (paper: 0.1)")
    grip_per_load: float = _field(2.0, 0.0, 100.0, traced=True,
                                  doc="the load-following grip: N of mean passive force per N of load the fingertips "
                                      "carry (controller/grip.py)")
    load_filter_alpha: float = _field(0.05, 0.0, 1.0, lo_open=True, traced=True,
                                      doc="EMA weight of the summed fingertip forces (the load)")
    grip_rise_n_s: float = _field(20.0, 0.0, 1000.0, traced=True, doc="fastest rise of the load-following grip")
    grip_fall_n_s: float = _field(2.0, 0.0, 1000.0, traced=True, doc="fastest fall of the load-following grip")
    kp_pos: float = _field(0.8, 0.0, 1.0, traced=True, doc="fraction of the eq. 1 displacement commanded per cycle")
    explorer_eq1_weight: float = _field(1.0, 0.0, 1.0, traced=True,
                                        doc="share of eq. 1's displacement the exploring finger takes in EXPLORE "
                                            "(0: it stands while the passive fingers correct the object, 1: it "
                                            "moves with the object)")
    kf_p: float = _field(1e-3, 0.0, 0.05, traced=True, doc="m/N on the change of force error (velocity-form PI)")
    kf_i: float = _field(3e-4, 0.0, 0.01, traced=True, doc="m/N per cycle on the force error")
    ik_damping_m: float = _field(0.01, 1e-5, 0.2, traced=True, doc="DLS damping mu")
    max_step_m: float = _field(0.002, 1e-5, 0.02, traced=True, doc="largest Cartesian correction per cycle")
    contact_filter_alpha: float = _field(0.05, 0.0, 1.0, lo_open=True, traced=True)
    force_filter_alpha: float = _field(0.2, 0.0, 1.0, lo_open=True, traced=True)
    char_length_m: float = _field(0.03, 0.001, 0.2, traced=True,
                                  doc="grasp-scale length L for G's torque rows and phi_m")
    force_plan: str = _field("centroid", choices=("centroid", "friction"),
                             doc="three-finger sets: the paper's centroid plan, or the internal forces "
                                 "furthest inside the friction cones (force_planner.friction_plan); grasp "
                                 "synthesis checks closure with the same plan")
    friction_plan_min_share: float = _field(0.2, 0.0, 1.0, traced=True,
                                            doc="friction plan: least share of the mean force a passive finger keeps")
    friction_plan_sharpness: float = _field(200.0, 1.0, 1e4, traced=True,
                                            doc="friction plan: softmax sharpness over the candidates' scores")


@dataclasses.dataclass(frozen=True)
class ExplorationConfig(Section):
    """Algorithm 1 (surface exploration following an estimated gradient)."""

    _key = "explore"
    objective: str = _field("hierarchical", choices=("hierarchical", "superposition", "manipulability", "stability"),
                            traced=True)
    stability_threshold: float = _field(0.9, 0.0, 1e6, traced=True,
                                        doc="phi_s, relative to the same three-finger set's value at release, "
                                            "above which phi_m is followed (else phi_s)")
    superposition_weight: float = _field(0.5, 0.0, 1.0, traced=True, doc="weight of phi_m in the linear superposition")
    eta: float = _field(5e-5, 0.0, 1.0, traced=True, doc="gain: commanded contact speed (m/s) per unit gradient (1/m)")
    max_speed_m_s: float = _field(0.01, 0.0, 1.0, traced=True, doc="slide speed limit (the force loop must keep up)")
    update_every: int = _field(10, 1, 1000, traced=True, doc="n: control cycles between gradient re-estimates")
    max_cycles: int = _field(100, 1, 100_000, doc="N_max (sets the schedule: a new compile)")
    grad_init_std: float = _field(15.0, 0.0, 1e4, traced=True,
                                  doc="sigma of the random initial gradient, 1/m (paper: 0.15 per cm)")
    grad_max: float = _field(100.0, 0.0, 1e6, lo_open=True, traced=True, doc="norm limit of one raw estimate (1/m)")
    smoothing: float = _field(0.9, 0.0, 1.0, hi_open=True, traced=True, doc="lambda of the sliding average")
    epsilon: float = _field(1.0, 0.0, 1e6, traced=True, doc="stop when the tangential gradient norm falls below (1/m)")
    estimator: str = _field("per_axis", choices=("per_axis", "least_squares", "min_norm"), doc="a new compile")
    ls_window: int = _field(4, 2, 64, doc="least_squares: the last updates fitted together (a new compile)")
    filter: str = _field("paper", choices=("paper", "momentum", "adam"), doc="optax chain: a new compile")


# named defaults of the gait (config.io applies a preset under the keys a file or --set gives):
# "regrasp", the default: the thumb's visit first, then the fore, ring and middle fingers, each
# relaxed finger returned to its release direction after MOVE (RETURN: no finger is carried
# step after step onto its joint limits; docs/results.md) and, where it then feels no touch,
# brought to the surface (seek_speed_m_s), and a grip that follows the load the fingertips carry
# (load_grip_max_n), and the turn left to the fingers' visits while the thumb's visit holds
# the object still (thumb_step_share); "paper": the paper's gait, R, M, F, T without RETURN,
# the seek or the load-following grip, one step a visit (reproduce fig5-7 and
# sweeps/paper.toml use it)
GAIT_PRESETS = {
    "regrasp": {"order": ["th", "ff", "rf", "mf"], "reposition": True, "seek_speed_m_s": 0.01,
                "load_grip_max_n": 4.0, "thumb_step_share": 0.5},
    "paper": {"order": ["rf", "mf", "ff", "th"], "reposition": False, "seek_speed_m_s": 0.0, "load_grip_max_n": 0.0,
              "thumb_step_share": 1.0},
}


@dataclasses.dataclass(frozen=True)
class GaitConfig(Section):
    """Finger gait S_none -> S_X -> S_none -> S_Y -> ... over the fingers of `order`."""

    _key = "gait"
    _presets = GAIT_PRESETS
    preset: str = _field("regrasp", choices=tuple(GAIT_PRESETS),
                         doc="named defaults of order, reposition, seek_speed_m_s, load_grip_max_n and "
                             "thumb_step_share (GAIT_PRESETS); keys set beside it win")
    order: tuple[str, ...] = _field(tuple(GAIT_PRESETS["regrasp"]["order"]), choices=FINGERS)
    cycles: int = _field(1, 0, 1000, doc="K gait cycles (each visits every finger once)")
    max_visits: int = _field(0, 0, 100_000, doc="stop after this many finger visits (0: all K cycles)")
    fixed_cycles: int = _field(30, 1, 100_000, doc="grasp with the object welded")
    settle_cycles: int = _field(50, 1, 100_000, doc="released, all four fingers under force control")
    relax_cycles: int = _field(50, 1, 100_000)
    move_cycles: int = _field(80, 1, 100_000, doc="MOVE length at the default step (at least this)")
    move_speed_rad_s: float = _field(0.0, 0.0, 100.0,
                                     doc="if > 0, MOVE lasts at least |rotation_step_rad| / (this x control dt) "
                                         "cycles: a larger step turns at the same mean speed (0: move_cycles "
                                         "whatever the step)")
    regrip_cycles: int = _field(50, 1, 100_000)
    rotation_step_rad: float = _field(math.radians(5.0), -0.5, 0.5, traced=True,
                                      doc="per finger visit on average (thumb_step_share: the thumb's visit's part), "
                                          "about the object's x axis (traced: steps of either sign "
                                          "share a program, unless move_speed_rad_s sets MOVE's length from it)")
    reposition: bool = _field(GAIT_PRESETS["regrasp"]["reposition"],
                              doc="beyond the paper: after MOVE the relaxed finger lifts off and "
                                  "returns to its contact direction at release (RETURN)")
    return_cycles: int = _field(80, 1, 100_000, doc="RETURN phase length (with reposition)")
    return_lead_steps: float = _field(1.0, -10.0, 10.0, doc="RETURN aims this many rotation steps against "
                                      "the turn from the release direction")
    reposition_clearance_m: float = _field(0.003, 0.0, 0.05, doc="lift-off height of the returning fingertip")
    reposition_speed_m_s: float = _field(0.04, 1e-4, 1.0, doc="speed limit of the returning fingertip")
    seek_speed_m_s: float = _field(GAIT_PRESETS["regrasp"]["seek_speed_m_s"], 0.0, 0.1, traced=True,
                                   doc="beyond the paper: in EXPLORE and REGRIP the active finger approaches the "
                                       "tracked object centre at this speed while its filtered force reads under a "
                                       "quarter of the touch force (0: the paper's force loop alone, along the "
                                       "normal it last felt)")
    thumb_step_share: float = _field(GAIT_PRESETS["regrasp"]["thumb_step_share"], 0.0, 1.0,
                                     doc="beyond the paper: the rotation steps the thumb's visit turns; the other "
                                         "fingers' visits share the rest, so a gait cycle turns one step per finger "
                                         "(1: the paper's step a visit; controller/gait.step_shares)")
    load_grip_max_n: float = _field(GAIT_PRESETS["regrasp"]["load_grip_max_n"], 0.0, 5.0, traced=True,
                                    doc="beyond the paper: the ceiling of a grip that follows the load the "
                                        "fingertips carry (controller/grip.py; at or below controller.grip_force_n: "
                                        "the paper's constant grip)")

    @classmethod
    def of_preset(cls, preset: str, **fields) -> GaitConfig:
        """The preset's gait with `fields` over it (what a file with gait.preset gives)."""
        named = {k: tuple(v) if isinstance(v, list) else v for k, v in GAIT_PRESETS[preset].items()}
        return cls(**{"preset": preset, **named, **fields})

    def validate(self):
        if not self.order:
            raise ConfigError("gait.order: expected at least one finger")
        if len(set(self.order)) != len(self.order):
            raise ConfigError(f"gait.order: fingers must not repeat, got {list(self.order)}")


@dataclasses.dataclass(frozen=True)
class EpisodeConfig(Section):
    _key = "episode"
    batch: int = _field(8, 1, 10_000_000)
    seed: int = _field(0, 0, 2**31 - 1, traced=True,
                       doc="the episodes' keys fold it with their index; traced: any seed, one compiled program")
    log_every: int = _field(5, 1, 10_000, doc="log decimation, control cycles")
    log_qpos: bool = _field(False, doc="keep the physics state (qpos) in the log, for `mjx-regrasp replay`; "
                            "off: sweeps stay lean")
    drop_distance_m: float = _field(0.02, 1e-4, 1.0, doc="object this far from its target: dropped")
    position_bound_m: float = _field(0.001, 0.0, 1.0, doc="the paper's bound: 0.1 cm")
    orientation_bound_rad: float = _field(0.01, 0.0, 1.0, doc="the paper's bound: 0.01 rad")


@dataclasses.dataclass(frozen=True)
class Config(Section):
    _key = "config"
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    object: ObjectConfig = dataclasses.field(default_factory=ObjectConfig)
    grasp: GraspConfig = dataclasses.field(default_factory=GraspConfig)
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    hold: HoldConfig = dataclasses.field(default_factory=HoldConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    explore: ExplorationConfig = dataclasses.field(default_factory=ExplorationConfig)
    estimator: EstimatorConfig = dataclasses.field(default_factory=EstimatorConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    episode: EpisodeConfig = dataclasses.field(default_factory=EpisodeConfig)


# ----------------------------------------------------------------- traced / static split


def sections() -> dict[str, type]:
    """Config section name -> its dataclass."""
    hints = typing.get_type_hints(Config)
    return {f.name: hints[f.name] for f in dataclasses.fields(Config) if not f.name.startswith("_")}


def traced_fields(section_cls: type) -> tuple[dataclasses.Field, ...]:
    """The section's fields marked traced=True, in declaration order."""
    return tuple(f for f in dataclasses.fields(section_cls) if f.metadata.get("traced"))


def is_traced(key: str) -> bool:
    """Whether the dotted config key enters the episode program as an input array."""
    section, _, name = key.partition(".")
    cls = sections().get(section)
    return cls is not None and any(f.name == name for f in traced_fields(cls))


def traced_keys() -> tuple[str, ...]:
    return tuple(f"{s}.{f.name}" for s, cls in sections().items() for f in traced_fields(cls))


def traced_in(cfg: Config, key: str) -> bool:
    """Whether `key` enters this config's program as an input: a traced field, but the
    rotation step where gait.move_speed_rad_s derives MOVE's length (a static count) from it."""
    if key == "gait.rotation_step_rad" and cfg.gait.move_speed_rad_s > 0:
        return False
    return is_traced(key)

