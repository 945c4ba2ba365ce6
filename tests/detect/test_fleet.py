"""`Fleet` (many arms per step) against one `Monitor` per arm: the same codes, scores to rounding,
for every generator kind and rule, non-finite samples, arms joining, leaving and reset."""

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from fdi.evaluate.calibrate import calibrate
from fdi.detect.detector import Detector
from fdi.detect.fleet import rows_finite
from fdi.detect.rule import NOT_ASSESSED
from fdi.testing.synthetic import synthetic_recording
from tests.physics import physics_detector, twolink_runs
from tests.tolerances import ROUNDING, assert_clear_of_threshold, threshold_between


@pytest.fixture(scope="module")
def runs():
    return twolink_runs()


def with_nonfinite(q, qd, tau):
    """Copies with NaN / inf at a few samples of some arms (not of arm 0)."""
    q, qd, tau = q.clone(), qd.clone(), tau.clone()
    qd[1, 12, 0] = math.nan   # a dropped velocity
    q[2, 30:33] = math.nan    # three lost samples
    tau[-1, 25, -1] = math.inf
    return q, qd, tau


def assert_fleet_matches_monitors(detector: Detector, q, qd, tau) -> np.ndarray:
    """Step a fleet and one Monitor per arm through runs `(B, T, dof)`; returns the codes `(T, B)`."""
    B, T = q.shape[:2]
    fleet, monitors = detector.fleet(B), [detector.monitor() for _ in range(B)]
    codes, expected, scores = [], [], []
    for t in range(T):
        s = min(t, tau.shape[1] - 1)
        codes.append(fleet.step(q[:, t], qd[:, t], tau[:, s]))
        expected.append([m.step(q[b, t], qd[b, t], tau[b, s]) for b, m in enumerate(monitors)])
        torch.testing.assert_close(fleet.scores, torch.stack([m.scores for m in monitors]), rtol=0,
                                   atol=ROUNDING, equal_nan=True)
        scores.append(fleet.scores.clone())
        assert fleet.run_lengths.tolist() == [list(m.run_lengths) for m in monitors]
    assert_clear_of_threshold(torch.stack(scores), detector.threshold)  # so exact equality is meaningful
    codes = np.stack(codes)
    assert codes.dtype == np.int64 and codes.tolist() == expected
    assert (codes[0] == 0).all()
    return codes


def rule_variant(detector: Detector, rule: str, q, qd, tau) -> Detector:
    """The MLP detector with the unknown-fault rule, the residual gate or a calibrated threshold."""
    if rule == "catalogue":
        return detector
    plain = detector.detect(q, qd, tau)
    if rule == "unknown_rule":
        return Detector(detector.residual, detector.rbfn, detector.feature_scale,
                        replace(detector.spec, unknown_threshold=threshold_between(plain.novelty, 0.3, 0.6),
                                unknown_consecutive=detector.n_consecutive + 2))
    if rule == "residual_gate":
        gate = threshold_between(plain.novelty.amax(-1)[plain.scores.amax(-1) > detector.threshold], 0.1, 0.5)
        return Detector(detector.residual, detector.rbfn, detector.feature_scale,
                        replace(detector.spec, residual_gate=gate))
    # calibrated on other (validation) runs' fault-free patterns, with the unknown-fault rule
    validation = synthetic_recording(detector, [0, 1, 2, 0, 1, 2], 50, onset=20, seed=11)
    batch = detector.detect(validation["q"], validation["qd"], validation["tau"])
    fault_free = (validation["labels"] == 0).unsqueeze(-1)
    result = calibrate(batch.scores.where(fault_free, math.nan), batch.novelty.where(fault_free, math.nan),
                       detector.n_consecutive, false_alarm_rate=0.2, floor=0.05, unknown_margin=1.2)
    return Detector(detector.residual, detector.rbfn, detector.feature_scale,
                    replace(detector.spec, threshold=result.threshold, unknown_threshold=result.unknown_threshold))


@pytest.mark.parametrize("rule", ["catalogue", "unknown_rule", "residual_gate", "calibrated"])
def test_mlp_fleet_decides_as_one_monitor_per_arm(detector, recording, rule):
    q, qd, tau = with_nonfinite(recording["q"], recording["qd"], recording["tau"])
    d = rule_variant(detector, rule, recording["q"], recording["qd"], recording["tau"])
    if rule == "calibrated":
        assert d.threshold != detector.threshold and d.unknown_threshold is not None
    codes = assert_fleet_matches_monitors(d, q, qd, tau)
    assert (codes > 0).any() and (codes == NOT_ASSESSED).any()
    if rule == "unknown_rule":
        assert (codes > len(d.faults)).any()  # the unknown-fault rule declares


@pytest.mark.parametrize("rule", ["catalogue", "unknown_rule", "residual_gate"])
@pytest.mark.parametrize("kind", ["model", "momentum", "momentum_band", "hybrid"])
def test_physics_fleet_decides_as_one_monitor_per_arm(kind, rule, runs):
    d = physics_detector(kind, runs, rule)
    # the three runs twice: arms with the same data but other missing samples
    q, qd, tau = with_nonfinite(*(torch.cat([x, x]) for x in (runs.q, runs.qd, runs.tau)))
    codes = assert_fleet_matches_monitors(d, q, qd, tau)
    # the untrained hybrid correction: its gate holds every declaration on these runs
    assert (codes > 0).any() or (kind, rule) == ("hybrid", "residual_gate")
    assert (codes == NOT_ASSESSED).any()
    assert (codes[:, 0] != NOT_ASSESSED).all()  # arm 0 has no missing sample
    if rule == "unknown_rule":
        assert (codes > len(d.faults)).any()


def schedule_matches_monitors(d: Detector, q, qd, tau) -> None:
    """Arms join, leave and are reset while the fleet runs; each arm's codes equal those of a Monitor
    created when it joined (and reset with it); arm k streams run k % R of the recording from its
    own start."""
    R, T = q.shape[:2]
    fleet = d.fleet(2)
    arms = {i: (d.monitor(), i % R, 0) for i in fleet.ids}  # id: (monitor, run, first sample)
    seen = []
    for t in range(T):
        fresh = fleet.ids if t == 0 else []  # arms whose first step this is
        if t == 8:
            fresh = fleet.add()
            assert fresh == [2] and fleet.ids == [0, 1, 2]
        if t == 15:
            fleet.remove([1])
            del arms[1]
            assert fleet.ids == [0, 2]
        if t == 25:
            fleet.reset([0])
            arms[0][0].reset()
            fresh = [0]
        if t == 30:
            fresh = fleet.add(2)
            assert fresh == [3, 4] and fleet.ids == [0, 2, 3, 4]  # ids are not reused
        arms.update({i: (d.monitor(), i % R, t) for i in fresh if i not in arms})
        rows = [arms[i] for i in fleet.ids]
        x = [np.stack([v[run, min(t - start, v.shape[1] - 1)].numpy() for _, run, start in rows])
             for v in (q, qd, tau)]
        codes = fleet.step(*x)
        expected = [m.step(x[0][b], x[1][b], x[2][b]) for b, (m, _, _) in enumerate(rows)]
        assert codes.tolist() == expected
        seen += expected
        assert [codes[fleet.ids.index(i)] for i in fresh] == [0] * len(fresh)
    assert max(seen) > 0 and NOT_ASSESSED in seen


def test_arms_join_leave_and_reset_like_fresh_monitors(detector, recording):
    q, qd, tau = with_nonfinite(recording["q"], recording["qd"], recording["tau"])
    schedule_matches_monitors(detector, q, qd, tau)


def test_momentum_arms_join_leave_and_reset_like_fresh_monitors(runs):
    d = physics_detector("momentum_band", runs)
    schedule_matches_monitors(d, *with_nonfinite(runs.q, runs.qd, runs.tau))


def test_fleet_is_a_snapshot_of_the_detector(detector, recording):
    d = copy.deepcopy(detector)
    fleet, monitor = d.fleet(1), d.monitor()
    with torch.no_grad():
        d.rbfn.weights.zero_()
        d.residual.mlp.net[0].weight.zero_()
    q, qd, tau = (recording[k][3] for k in ("q", "qd", "tau"))
    codes = [fleet.step(q[t:t + 1], qd[t:t + 1], tau[t:t + 1])[0] for t in range(len(q))]
    assert codes == [monitor.step(q[t], qd[t], tau[t]) for t in range(len(q))] and max(codes) > 0


def test_removed_arms_are_gone(detector, recording):
    q, qd, tau = (recording[k][:, 0] for k in ("q", "qd", "tau"))
    fleet = detector.fleet(4)
    fleet.remove([1, 3])
    assert fleet.ids == [0, 2] and len(fleet) == 2 and fleet.scores.shape == (2, 2)
    with pytest.raises(ValueError, match=r"arm ids \[1\] are not in the fleet \(ids \[0, 2\]\)"):
        fleet.reset([1])
    with pytest.raises(ValueError, match=r"arm ids \[7\] are not in the fleet"):
        fleet.remove([0, 7])
    assert fleet.ids == [0, 2]  # a failed removal removes nothing
    fleet.step(q[:2], qd[:2], tau[:2])
    fleet.step(q[:2], qd[:2], tau[:2])
    assert fleet.scores.isfinite().all()
    fleet.reset()
    assert fleet.step(q[:2], qd[:2], tau[:2]).tolist() == [0, 0] and fleet.scores.isnan().all()
    assert fleet.run_lengths.eq(0).all()
    fleet.remove(fleet.ids)
    assert fleet.step(q[:0], qd[:0], tau[:0]).shape == (0,)


def test_bad_samples_name_the_expected_shape(detector, recording):
    q, qd, tau = (recording[k][:, 0] for k in ("q", "qd", "tau"))  # (4, 3): four arms of 3 joints
    fleet = detector.fleet(4)
    with pytest.raises(ValueError, match=r"qd: expected shape \(4, 3\) .* got \(4, 2\)"):
        fleet.step(q, qd[:, :2], tau)
    with pytest.raises(ValueError, match=r"q: expected shape \(4, 3\) .*4 arms.* got \(3, 3\)"):
        fleet.step(q[:3], qd[:3], tau[:3])
    with pytest.raises(ValueError, match=r"tau: expected shape \(4, 3\) .* got \(3,\)"):
        fleet.step(q, qd, tau[0])
    with pytest.raises(ValueError, match="arms"):
        detector.fleet(-1)
    assert fleet.step(q, qd, tau).tolist() == [0] * 4  # the errors left the fleet unchanged


def test_rows_finite_is_exact_at_the_extremes():
    x = torch.tensor([[1.0, -2.0], [math.nan, 0.0], [0.0, math.inf], [-math.inf, 1.0], [1.7e308, 1.7e308],
                      [-0.0, 5e-324]], dtype=torch.float64)
    assert rows_finite(x).tolist() == [True, False, False, False, True, True]
    assert rows_finite(x).tolist() == torch.isfinite(x).all(-1).tolist()
