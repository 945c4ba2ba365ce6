"""The model-based generators one sample at a time (`Monitor`) give the batched detector's
residuals, scores and decisions, non-finite samples included."""

import math

import pytest
import torch

from tests.physics import KINDS, physics_detector, twolink_runs
from tests.tolerances import ROUNDING, assert_clear_of_threshold

# the stream runs the batched code on one pattern at a time (other kernels): scores agree to rounding
TOL = dict(rtol=0, atol=ROUNDING)


@pytest.fixture(scope="module")
def runs():
    return twolink_runs()


@pytest.mark.parametrize("rule", ["catalogue", "unknown_rule", "residual_gate"])
@pytest.mark.parametrize("kind", KINDS)
def test_monitor_matches_detect(kind, rule, runs):
    unknown = rule == "unknown_rule"
    detector = physics_detector(kind, runs, rule)
    q, qd, tau = runs.q.clone(), runs.qd.clone(), runs.tau.clone()
    qd[2, 40, 0] = math.nan  # a dropped sample: two patterns not assessed, then the stream goes on
    batch = detector.detect(q, qd, tau)
    assert_clear_of_threshold(batch.scores, detector.threshold)  # so the two paths decide alike
    if unknown:
        assert_clear_of_threshold(batch.novelty, detector.unknown_threshold)
        assert bool((batch.alarms > 2).any())
    if rule == "residual_gate":
        assert_clear_of_threshold(batch.novelty.amax(-1), detector.residual_gate)
    for b in range(3):
        monitor = detector.monitor()
        codes, scores = [], []
        for t in range(q.shape[1]):
            codes.append(monitor.step(q[b, t], qd[b, t], tau[b, min(t, tau.shape[1] - 1)]))
            scores.append(monitor.scores.clone())
        assert codes[0] == 0 and codes[1:] == batch.alarms[b].tolist()
        torch.testing.assert_close(torch.stack(scores[1:]), batch.scores[b], equal_nan=True, **TOL)
    assert batch.not_assessed[2].sum() == 2
