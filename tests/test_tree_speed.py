"""The issue's speed targets at 4 800-d (slow: about two minutes on one core)."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from cortexdev.experiments.trees import Config, retrieval, update_times


@pytest.mark.slow
def test_speed_targets_at_4800_dimensions_and_10000_prototypes():
    config = Config(n_timing=3000, timing_repeats=3, sizes=(1000, 10000), n_queries=200, n_test=500)
    with threadpool_limits(limits=1):
        small, large = retrieval(config)
        timing, _ = update_times(config)
    assert large["n_prototypes"] == 10000
    assert large["lbihdr_query_ms"] <= 1.0
    assert large["speedup"] >= 5.0
    assert large["lbihdr_accuracy"] >= large["knn_accuracy"] - 0.02
    assert timing["update_rate_hz"] >= 100
    assert timing["max_over_median"] <= 20
    # 10x the prototypes: query time may grow by the depth's share, not 10x.
    assert large["lbihdr_query_ms"] / small["lbihdr_query_ms"] < 1 + 2 * np.log10(10)
