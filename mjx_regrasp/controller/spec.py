"""What the controller may know besides its Observations: its own settings and the control
period (the latency it assumes of its vision comes traced, in its params). Never the object,
the grasp, the world's noise or the physics: the world builds a spec from the experiment's
config (`world.episode.controller_spec`), and nothing else of that config reaches the controller."""

from __future__ import annotations

import dataclasses

from mjx_regrasp.config.schema import ControllerConfig, EstimatorConfig, ExplorationConfig, GaitConfig


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """The controller's static structure (hashable: a program's cache key). Its traced numbers
    come as `params.ControlParams` at every step."""

    controller: ControllerConfig = ControllerConfig()
    explore: ExplorationConfig = ExplorationConfig()
    estimator: EstimatorConfig = EstimatorConfig()
    gait: GaitConfig = GaitConfig()
    control_dt_s: float = 0.01
    log_every: int = 5  # cycles whose ControlInfo the caller keeps: the quality measures are computed there
