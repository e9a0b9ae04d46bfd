"""The E3M5 hand's kinematic model and one clean reading of the default grasp, stored as
arrays so that the controller's tests need no simulator. tests/world/test_hand_model.py
checks that they are what the MJCF and the world give now, and rewrites them with
`MJX_REGRASP_WRITE_FIXTURES=1`."""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_regrasp.controller.kinematics import HandKinematics
from mjx_regrasp.controller.observation import Observation

PATH = Path(__file__).resolve().parent / "hand_e3m5.npz"


def arrays(kin: HandKinematics, ctrl0, obs: Observation) -> dict[str, np.ndarray]:
    out = {f"kin.{f.name}": np.asarray(getattr(kin, f.name)) for f in dataclasses.fields(kin)}
    out |= {f"obs.{k}": np.asarray(v) for k, v in obs._asdict().items()}
    return out | {"ctrl0": np.asarray(ctrl0)}


def load(path: Path = PATH) -> tuple[HandKinematics, jnp.ndarray, Observation]:
    """(hand model, initial servo targets (14,), a clean reading at the initial grasp)."""
    with np.load(path) as z:
        kin = HandKinematics(**{f.name: jnp.asarray(z[f"kin.{f.name}"]) for f in dataclasses.fields(HandKinematics)})
        obs = Observation(**{k: jnp.asarray(z[f"obs.{k}"]) for k in Observation._fields})
        return kin, jnp.asarray(z["ctrl0"]), obs


def noisy(obs: Observation, key, contact_std_m=0.003, force_std_n=0.1) -> Observation:
    """The paper's tactile and force noise on a clean reading."""
    kp, kf = jax.random.split(key)
    return obs._replace(contact_pos_m=obs.contact_pos_m + contact_std_m * jax.random.normal(kp, (4, 3)),
                        normal_force_n=obs.normal_force_n + force_std_n * jax.random.normal(kf, (4,)))
