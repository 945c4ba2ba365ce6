import tracemalloc
from dataclasses import replace

import numpy as np
import pytest
import torch

from fdi.detect.detector import Detector
from fdi.detect.monitor import Monitor
from fdi.detect.rule import NOT_ASSESSED
from fdi.testing.synthetic import synthetic_detector, synthetic_recording
from tests.detect.programs import run_program, session
from tests.tolerances import ROUNDING, assert_clear_of_threshold, threshold_between


def stream(monitor, q, qd, tau, convert=lambda x: x):
    """Step a monitor through one run; returns the codes of steps 1.. and the scores after each."""
    codes, scores = [], []
    monitor.reset()
    assert monitor.step(convert(q[0]), convert(qd[0]), convert(tau[0])) == 0  # no previous sample
    for i in range(1, len(q)):
        codes.append(monitor.step(convert(q[i]), convert(qd[i]), convert(tau[i])))
        scores.append(monitor.scores.clone())
    return codes, torch.stack(scores)


@pytest.mark.parametrize("convert", [lambda x: x.numpy(), lambda x: x, lambda x: x.tolist(),
                                     lambda x: x.float()], ids=["numpy", "torch", "list", "float32"])
def test_monitor_agrees_with_detect_sample_by_sample(detector, recording, convert):
    q, qd, tau = recording["q"], recording["qd"], recording["tau"]
    if convert(q[0, 0]).__class__ is torch.Tensor and convert(q[0, 0]).dtype == torch.float32:
        q, qd, tau = q.float(), qd.float(), tau.float()  # the same values for detect
    batch = detector.detect(q, qd, tau)
    assert_clear_of_threshold(batch.scores, detector.threshold)  # so the two paths decide alike
    monitor = detector.monitor()
    for b in range(q.shape[0]):
        codes, scores = stream(monitor, q[b], qd[b], tau[b], convert)
        assert codes == batch.alarms[b].tolist()
        torch.testing.assert_close(scores, batch.scores[b], rtol=0, atol=ROUNDING)
        first = next((s for s, c in enumerate([0] + codes) if c > 0), -1)
        assert first == int(batch.first_alarm[b])  # first_alarm: the step that first returns a fault
        assert monitor.samples == q.shape[1]


# The Monitor, and the Monitor with its ONNX export (an export per detector: slow).
PATHS = ["monitor", pytest.param("export", marks=pytest.mark.slow)]


def assert_monitor_and_export_decide_as(d, batch, recording, tmp_path, path):
    """The Monitor, and with path "export" the ONNX export too, give `batch`'s alarms on every run
    of `recording`."""
    program = session(d.export(tmp_path / "monitor.onnx")) if path == "export" else None
    monitor = d.monitor()
    for b in range(recording["q"].shape[0]):
        q, qd, tau = (recording[k][b] for k in ("q", "qd", "tau"))
        codes, _ = stream(monitor, q, qd, tau)
        assert codes == batch.alarms[b].tolist()
        if program is not None:
            assert run_program(program, q.numpy(), qd.numpy(), tau.numpy())[0] == [0, *codes]


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("wait", [None, 6], ids=["N", "longer_wait"])
def test_monitor_and_export_agree_with_detect_under_the_unknown_fault_rule(detector, recording, path, wait, tmp_path):
    novelty = detector.detect(recording["q"], recording["qd"], recording["tau"]).novelty
    spec = replace(detector.spec, unknown_threshold=threshold_between(novelty, 0.3, 0.6))
    d = Detector(detector.residual, detector.rbfn, detector.feature_scale, replace(spec, unknown_consecutive=wait))
    batch = d.detect(recording["q"], recording["qd"], recording["tau"])
    if wait is not None:  # the longer wait changes decisions, and the file keeps it
        plain = Detector(detector.residual, detector.rbfn, detector.feature_scale, spec)
        assert batch.alarms.tolist() != plain.detect(recording["q"], recording["qd"], recording["tau"]).alarms.tolist()
        assert Detector.load(d.save(tmp_path / "detector.pt")).unknown_consecutive == wait
    assert_clear_of_threshold(batch.scores, d.threshold)
    assert_clear_of_threshold(batch.novelty, d.unknown_threshold)
    assert bool((batch.alarms > len(d.faults)).any())  # the rule fires somewhere
    assert d.alarm_names == [*d.faults, "unknown_joint0", "unknown_joint2"]
    assert_monitor_and_export_decide_as(d, batch, recording, tmp_path, path)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("unknown", [False, True], ids=["gate", "gate_and_unknown_rule"])
def test_monitor_and_export_agree_with_detect_under_the_residual_gate(detector, recording, unknown, path, tmp_path):
    plain = detector.detect(recording["q"], recording["qd"], recording["tau"])
    novelty = plain.novelty
    # a gate among the residuals of the patterns whose outputs pass the threshold: it holds some
    gate = threshold_between(novelty.amax(-1)[plain.scores.amax(-1) > detector.threshold], 0.1, 0.5)
    d = Detector(detector.residual, detector.rbfn, detector.feature_scale,
                 replace(detector.spec, residual_gate=gate,
                         unknown_threshold=threshold_between(novelty, 0.5, 0.8) if unknown else None))
    batch = d.detect(recording["q"], recording["qd"], recording["tau"])
    assert_clear_of_threshold(batch.scores, d.threshold)
    assert_clear_of_threshold(batch.novelty.amax(-1), gate)
    assert batch.alarms.tolist() != plain.alarms.tolist()
    assert bool((batch.alarms > 0).any())  # the gate holds some declarations, not all
    assert_monitor_and_export_decide_as(d, batch, recording, tmp_path, path)
    again = Detector.load(d.save(tmp_path / "detector.pt"))
    assert again.residual_gate == gate and again.spec == d.spec


def test_monitor_contiguous_joints_and_float32_mlp():
    d = synthetic_detector(dof=4, joints=(1, 2), n_faults=3, n_centers=25, seed=5)  # float32 MLP
    rec = synthetic_recording(d, [0, 1, 2, 3], 40, onset=15, seed=6)
    batch = d.detect(rec["q"], rec["qd"], rec["tau"])
    assert (batch.first_alarm > 0).sum() == 3
    assert_clear_of_threshold(batch.scores, d.threshold)
    monitor = d.monitor()
    for b in range(4):
        codes, scores = stream(monitor, rec["q"][b].numpy(), rec["qd"][b].numpy(), rec["tau"][b].numpy())
        assert codes == batch.alarms[b].tolist()
        torch.testing.assert_close(scores, batch.scores[b], rtol=0, atol=ROUNDING)


def test_nonfinite_samples_do_not_corrupt_the_monitor(detector, recording):
    q, qd, tau = (recording[k][3].clone() for k in ("q", "qd", "tau"))
    q[5, 0] = float("nan")
    qd[27, 0] = float("inf")       # during the declared fault: patterns 26 and 27 are not assessed
    tau[35, 2] = float("nan")
    qd[44:47, 2] = float("nan")    # a burst: patterns 43..46
    q[12, 1] = float("nan")        # unmonitored joint
    expected = detector.detect(q, qd, tau)
    assert_clear_of_threshold(expected.scores, detector.threshold)
    monitor = detector.monitor()
    monitor.step(q[0], qd[0], tau[0])
    for i in range(1, 50):
        before = monitor.run_lengths
        code = monitor.step(q[i], qd[i], tau[i])
        assert code == int(expected.alarms[i - 1])
        if code == NOT_ASSESSED:
            assert monitor.run_lengths == before  # neither advanced nor reset
            assert bool(monitor.scores.isnan().all())
        else:
            torch.testing.assert_close(monitor.scores, expected.scores[i - 1], rtol=0, atol=ROUNDING)
    assert monitor.not_assessed == int(expected.not_assessed.sum()) == 8
    assert expected.alarms[24:30].tolist() == [1, 1, -1, -1, 1, 1]


def test_reset_starts_over(detector, recording):
    q, qd, tau = recording["q"][1], recording["qd"][1], recording["tau"][1]
    monitor = detector.monitor()
    first, _ = stream(monitor, q, qd, tau)
    for i in range(30):
        monitor.step(q[i], qd[i], tau[i])
    monitor.reset()
    assert (monitor.samples, monitor.not_assessed, monitor.run_lengths) == (0, 0, (0, 0))
    again, _ = stream(monitor, q, qd, tau)
    assert again == first


def test_step_allocates_nothing_that_grows(detector, recording):
    q, qd, tau = (recording[k][1].numpy() for k in ("q", "qd", "tau"))
    monitor = detector.monitor()
    buffers = [t.data_ptr() for t in (monitor._program.V, monitor._program.scores)]
    for i in range(50):
        monitor.step(q[i], qd[i], tau[i])
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU], profile_memory=True) as prof:
        for i in range(50):
            monitor.step(q[i], qd[i], tau[i])
    allocated = sum(e.cpu_memory_usage for e in prof.key_averages() if e.cpu_memory_usage > 0)
    assert allocated == 0  # every tensor op writes into a preallocated buffer
    tracemalloc.start()
    for i in range(2000):
        monitor.step(q[i % 50], qd[i % 50], tau[i % 50])
    start = tracemalloc.take_snapshot()
    for i in range(20000):
        monitor.step(q[i % 50], qd[i % 50], tau[i % 50])
    growth = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(start, "filename"))
    tracemalloc.stop()
    assert growth < 2048, f"{growth} bytes more after 20,000 steps"
    assert buffers == [t.data_ptr() for t in (monitor._program.V, monitor._program.scores)]


def test_bad_samples_raise_clear_errors(detector):
    monitor = detector.monitor()
    with pytest.raises(ValueError, match=r"q: expected one sample of all 3 joints, shape \(3,\), got \(2,\)"):
        monitor.step(np.zeros(2), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"tau: expected one sample .* got \(1, 3\)"):
        monitor.step(np.zeros(3), np.zeros(3), torch.zeros(1, 3))
    with pytest.raises(TypeError, match="qd: expected real numbers"):
        monitor.step(np.zeros(3), np.zeros(3, dtype=complex), np.zeros(3))
    with pytest.raises(TypeError, match="q: expected a tensor or array of numbers"):
        monitor.step("abc", np.zeros(3), np.zeros(3))
    assert monitor.samples == 0  # a refused sample leaves no trace
    with pytest.raises(ValueError, match="sample period 0.001 s does not match the detector's 0.01 s"):
        detector.monitor(dt=0.001)


def test_monitor_is_a_snapshot(detector, recording):
    monitor = detector.monitor()
    assert isinstance(monitor, Monitor) and monitor.faults == ("fault1", "fault2") and monitor.dof == 3
    q, qd, tau = recording["q"][2], recording["qd"][2], recording["tau"][2]
    before, _ = stream(monitor, q, qd, tau)
    fresh = detector.monitor()
    after, _ = stream(fresh, q, qd, tau)
    assert before == after
