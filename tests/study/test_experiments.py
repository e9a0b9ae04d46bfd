"""metrics.json (experiments.py): its means and counts are stats.summarize's, held only."""

import numpy as np
import pytest

from mjx_regrasp.config import load_config
from mjx_regrasp.study import experiments, stats


def test_metrics_document_counts_drops_and_averages_held_episodes():
    m = {"dropped": np.array([False, True, False]), "diverged": np.array([False, False, False]),
         "meets_bounds": np.array([True, False, False]), "position_error_max_m": np.array([1e-4, 9.0, 3e-4]),
         "regrasps_completed": np.array([4, 1, 4])}
    doc = experiments.metrics_document(load_config(), m, 1.0, {"label": np.array(["a", "b", "c"], dtype=object)})
    assert doc["counts"] == {"episodes": 3, "dropped": 1, "diverged": 0, "held": 2}
    assert doc["mean"]["position_error_max_m"] == pytest.approx(2e-4)  # the drop is not averaged
    assert doc["mean"]["dropped"] == pytest.approx(1 / 3) and doc["mean"]["meets_bounds"] == pytest.approx(1 / 3)
    lo, hi = stats.wilson_interval(1, 3)
    assert (doc["summary"]["success_ci_low"], doc["summary"]["success_ci_high"]) == pytest.approx((lo, hi))
    assert doc["episodes"][1] == {"episode": 1, "dropped": True, "diverged": False, "meets_bounds": False,
                                  "position_error_max_m": 9.0, "regrasps_completed": 1, "label": "b"}
    assert "git_commit" in doc and "device" in doc
