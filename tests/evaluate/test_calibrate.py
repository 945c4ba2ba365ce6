import math

import pytest
import torch

from fdi.evaluate.calibrate import calibrate, sustained_levels
from fdi.detect.rule import decide


def test_sustained_level_by_hand():
    v = torch.tensor([[[0.1, 0.9], [0.7, 0.2], [0.8, 0.3], [0.6, 0.95], [0.2, 0.1]]], dtype=torch.float64)
    # output 0: windows of 2 have minima 0.1, 0.7, 0.6, 0.2 -> 0.7; output 1: 0.2, 0.2, 0.3, 0.1
    assert sustained_levels(v, 2).tolist() == [0.7]
    v[0, 2] = math.nan  # skipped, as the rule skips it: patterns 1 and 3 become neighbours
    assert sustained_levels(v, 2).tolist() == [0.6]
    assert sustained_levels(v[:, :1], 2).tolist() == [-math.inf]


@pytest.mark.parametrize("wait", [None, 6], ids=["unknown_rule_after_N", "after_6"])
@pytest.mark.parametrize("rate", [0.0, 0.1, 0.25])
def test_calibrated_thresholds_hold_the_false_alarm_target_and_are_tight(rate, wait):
    g = torch.Generator().manual_seed(0)
    scores = torch.rand(40, 100, 3, generator=g, dtype=torch.float64) ** 3
    novelty = torch.rand(40, 100, 2, generator=g, dtype=torch.float64) * 4
    c = calibrate(scores, novelty, 3, false_alarm_rate=rate, floor=0.05, unknown_margin=1.0, unknown_consecutive=wait)
    allowed = int(rate * 40)

    def alarmed(threshold, unknown):
        return int((decide(scores, 3, threshold, novelty=novelty, unknown_threshold=unknown,
                           unknown_consecutive=wait) > 0).any(1).sum())

    assert c.met and c.runs == 40 and c.threshold > 0.05
    assert alarmed(c.threshold, c.unknown_threshold) <= allowed
    assert alarmed(c.threshold * (1 - 1e-9), 1e9) > allowed                 # the scores' threshold is tight
    assert alarmed(c.threshold, c.unknown_threshold * (1 - 1e-9)) > allowed  # and so is the unknown one


def test_floor_margin_and_unreachable_target():
    scores = torch.full((3, 10, 1), 0.2, dtype=torch.float64)
    novelty = torch.full((3, 10, 2), 2.0, dtype=torch.float64)
    c = calibrate(scores, novelty, 3, false_alarm_rate=0.0, floor=0.5, unknown_margin=1.5)
    assert (c.threshold, c.score_level, c.unknown_threshold) == (0.5, pytest.approx(0.2), pytest.approx(3.0))
    c = calibrate(scores + 1.0, novelty, 3, false_alarm_rate=0.0, floor=0.5, unknown_margin=None)
    assert not c.met and c.threshold < 1 and c.unknown_threshold is None
    # unmet, with the unknown rule: its threshold holds every run's novelty (none quiet to spend on)
    c = calibrate(scores + 1.0, novelty, 3, false_alarm_rate=0.0, floor=0.5, unknown_margin=1.5)
    assert not c.met and c.unknown_threshold == pytest.approx(3.0)
    loud = scores.clone()
    loud[0] += 1.0  # one loud run of three, one allowed (rate 0.4): the unknown rule is set on the other two
    novelty[1:] = 1.0
    c = calibrate(loud, novelty, 3, false_alarm_rate=0.4, floor=0.5, unknown_margin=2.0)
    assert c.met and c.unknown_threshold == pytest.approx(2.0)
    with pytest.raises(ValueError, match="false_alarm_rate must lie in"):
        calibrate(scores, novelty, 3, false_alarm_rate=1.0, floor=0.5, unknown_margin=None)
    with pytest.raises(ValueError, match="calibration needs fault-free runs"):
        calibrate(scores[:0], novelty[:0], 3, false_alarm_rate=0.0, floor=0.5, unknown_margin=None)
