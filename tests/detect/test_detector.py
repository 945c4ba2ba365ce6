import subprocess
import sys
from pathlib import Path

import pytest
import torch

from fdi.detect.detector import Detector
from fdi.evaluate.metrics import run_metrics
from fdi.detect.rule import NOT_ASSESSED, decide
from fdi.testing.synthetic import synthetic_detector, synthetic_mlp, synthetic_recording
from fdi.rbf import RBFN
from fdi.residuals import MLPResidual
from tests.tolerances import ROUNDING, assert_clear_of_threshold

TWOLINK_JOINTS = ["shoulder", "elbow"]  # the bundled two-link arm's joint names


def reference_features(detector, q, qd, tau):
    """[residual, θ̇]/feature_scale from the ResidualMLP's own forward (not the folded program)."""
    J = detector.joints
    x = torch.cat([q[..., :-1, J], qd[..., :-1, J], tau[..., :q.shape[-2] - 1, J]], -1)
    with torch.no_grad():
        predicted = detector.mlp(x.to(detector.mlp.input_norm.mean.dtype)).double()
    measured = qd[..., 1:, J]
    return torch.cat([measured - predicted, measured], -1) / detector.feature_scale


def test_features_and_scores_match_the_modules(detector, recording):
    q, qd, tau = recording["q"], recording["qd"], recording["tau"]
    f = detector.features(q, qd, tau)
    assert f.shape == (4, 49, 4) and f.dtype == torch.float64
    # the folded program against the modules' forward; features reach ~10 (scaled): 10 × ROUNDING
    torch.testing.assert_close(f, reference_features(detector, q, qd, tau), rtol=0, atol=10 * ROUNDING)
    with torch.no_grad():
        torch.testing.assert_close(detector.scores(q, qd, tau), detector.rbfn(f), rtol=0, atol=ROUNDING)


@pytest.mark.parametrize("hidden, activation, increment, basis",
                         [((5, 4), "sigmoid", False, "gaussian"), (3, "relu", True, "cauchy"),
                          (4, "silu", True, "gaussian")])
def test_folding_other_mlp_and_rbfn_shapes(hidden, activation, increment, basis):
    mlp = synthetic_mlp(2, hidden, seed=3, dtype=torch.float64)
    mlp.hparams.activation, mlp.hparams.predict_increment = activation, increment
    mlp.net = torch.nn.Sequential(*[
        {"sigmoid": torch.nn.Sigmoid, "relu": torch.nn.ReLU, "silu": torch.nn.SiLU}[activation]()
        if isinstance(m, torch.nn.Tanh) else m for m in mlp.net])
    g = torch.Generator().manual_seed(1)
    rbfn = RBFN(torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=torch.float64), 2, basis=basis, bias=True,
                centers=torch.randn(7, 4, generator=g, dtype=torch.float64),
                weights=torch.randn(7, 2, generator=g, dtype=torch.float64),
                offset=torch.tensor([0.1, -0.2], dtype=torch.float64))
    d = Detector(MLPResidual([1, 0], mlp), rbfn, torch.tensor([0.1, 0.2, 0.3, 0.4]), robot="custom", dof=2,
                 joints=[1, 0], dt=0.01, faults=["a", "b"], n_consecutive=2)
    q, qd, tau = (torch.randn(3, 20, 2, generator=g, dtype=torch.float64) for _ in range(3))
    f = d.features(q, qd, tau)
    torch.testing.assert_close(f, reference_features(d, q, qd, tau), rtol=0, atol=ROUNDING)
    with torch.no_grad():
        torch.testing.assert_close(d.scores(q, qd, tau), rbfn(f), rtol=0, atol=ROUNDING)
    monitor = d.monitor()  # its numpy form of the same layers, activation and basis
    monitor.step(q[0, 0], qd[0, 0], tau[0, 0])
    stepped = []
    for t in range(1, q.shape[1]):
        monitor.step(q[0, t], qd[0, t], tau[0, t])
        stepped.append(monitor.scores.clone())
    torch.testing.assert_close(torch.stack(stepped), d.scores(q, qd, tau)[0], rtol=0, atol=ROUNDING)


def test_synthetic_faults_are_detected_and_isolated(detector):
    held_out = synthetic_recording(detector, [0, 0, 1, 2, 1, 2], 60, onset=25, seed=11)
    d = detector.detect(held_out["q"], held_out["qd"], held_out["tau"])
    m = run_metrics(d.alarms, held_out["labels"], 2)
    assert (m.false_alarms, m.missed, m.misisolated) == (0, 0, 0)
    assert d.fault == [None, None, "fault1", "fault2", "fault1", "fault2"]


def test_detection_fields_single_and_batched(detector, recording):
    q, qd, tau = recording["q"], recording["qd"], recording["tau"]
    batch = detector.detect(q, qd, tau)
    assert batch.scores.shape == (4, 49, 2) and batch.alarms.shape == (4, 49)
    assert batch.alarms.dtype == torch.int64 and batch.nonfinite.shape == (4, 50)
    assert batch.first_alarm.shape == (4,) and len(batch.fault) == 4
    assert_clear_of_threshold(batch.scores, detector.threshold)
    for b in range(4):
        single = detector.detect(q[b].numpy(), qd[b].numpy(), tau[b, :-1].numpy())  # numpy, T−1 torques
        # one run takes other BLAS kernels than the batch (matrix-vector against matrix-matrix):
        # scores agree to rounding, decisions exactly (no score is within rounding of the threshold)
        torch.testing.assert_close(single.scores, batch.scores[b], rtol=0, atol=ROUNDING)
        assert torch.equal(single.alarms, batch.alarms[b])
        fired = (single.alarms > 0).nonzero().flatten()
        if fired.numel():
            # first_alarm is the sample index: pattern first_alarm − 1 is the first with an alarm
            assert single.first_alarm == int(fired[0]) + 1 == int(batch.first_alarm[b])
            assert single.fault == detector.faults[int(single.alarms[fired[0]]) - 1] == batch.fault[b]
        else:
            assert single.first_alarm == int(batch.first_alarm[b]) == -1
            assert single.fault is None and batch.fault[b] is None
    assert batch.fault[0] is None and batch.fault[1:] == ["fault1", "fault2", "fault1"]
    assert torch.equal(batch.alarms, decide(batch.scores, detector.n_consecutive))  # all finite


def assessed_reference(scores, valid, n):
    """Alarms by the plain rule on the assessed patterns only, put back in place (−1 elsewhere)."""
    out = torch.full(valid.shape, NOT_ASSESSED)
    out[valid] = decide(scores[valid], n)
    return out


def test_nonfinite_samples_are_flagged_and_skipped(detector, recording):
    q, qd, tau = (recording[k][1].clone() for k in ("q", "qd", "tau"))
    q[22, 0] = float("nan")        # pattern 22 (x at sample 22)
    qd[30, 2] = float("inf")       # patterns 29 (θ̇ at 30) and 30 (x at 30)
    tau[40, 2] = -float("inf")     # pattern 40; tanh would saturate on it: must still be flagged
    q[10, 1] = float("nan")        # joint 1 is not monitored: no effect
    d = detector.detect(q, qd, tau)
    bad = [22, 29, 30, 40]
    assert d.not_assessed.nonzero().flatten().tolist() == bad
    assert d.nonfinite.nonzero().flatten().tolist() == [22, 30, 40]
    assert bool(d.scores[bad].isnan().all()) and bool(d.scores[~d.not_assessed].isfinite().all())
    clean = detector.detect(recording["q"][1], recording["qd"][1], recording["tau"][1])
    torch.testing.assert_close(d.scores[~d.not_assessed], clean.scores[~d.not_assessed], rtol=0, atol=0)
    assert torch.equal(d.alarms, assessed_reference(clean.scores, ~d.not_assessed, 3))
    # a declared fault's run continues across a not-assessed pattern: 29 and 30 are skipped
    assert d.alarms[26:34].tolist() == [1, 1, 1, -1, -1, 1, 1, 1]
    assert torch.equal(detector.alarms(d.scores), d.alarms)
    held = d.held_alarms()
    assert held[29].item() == held[30].item() == 1 and int(held.min()) >= 0


def test_nonfinite_at_the_start_and_all_nan():
    d = synthetic_detector(dof=2, joints=(0, 1), n_faults=1, n_centers=10, seed=2)
    rec = synthetic_recording(d, [1], 12, seed=3)
    q = rec["q"][0].clone()
    q[0] = float("nan")
    out = d.detect(q, rec["qd"][0], rec["tau"][0])
    assert out.not_assessed.tolist()[:2] == [True, False] and out.held_alarms()[0].item() == 0
    nan = torch.full((5, 2), float("nan"))
    out = d.detect(nan, nan, nan)
    assert out.alarms.tolist() == [NOT_ASSESSED] * 4 and out.first_alarm == -1 and out.fault is None


def test_overflowing_scores_are_not_assessed():
    mlp = synthetic_mlp(1, 3, dtype=torch.float64)
    centers = torch.tensor([[1.0, 1.0], [-1.0, 3.0]], dtype=torch.float64)
    rbfn = RBFN(torch.ones(2, dtype=torch.float64), 1, centers=centers, weights=torch.ones(2, 1, dtype=torch.float64))
    d = Detector(MLPResidual([0], mlp), rbfn, torch.ones(2), robot="custom", dof=1, joints=[0], dt=0.1, faults=["f"], n_consecutive=1)
    # finite samples: pattern 0's residual 1e308 − (−1e308) overflows to inf, so its scores are NaN
    qd = torch.tensor([[-1e308], [1e308], [0.0], [0.0]], dtype=torch.float64)
    zeros = torch.zeros(4, 1, dtype=torch.float64)
    out = d.detect(zeros, qd, zeros)
    assert out.nonfinite.sum() == 0
    assert out.not_assessed[0] and out.alarms[0].item() == NOT_ASSESSED and not out.not_assessed[2]
    assert torch.equal(out.not_assessed, out.scores.isnan().any(-1))
    assert bool(out.scores[~out.not_assessed].isfinite().all())
    monitor = d.monitor()
    assert [monitor.step(zeros[i], qd[i], zeros[i]) for i in range(4)][1:] == out.alarms.tolist()


def test_dof_joint_names_and_period_mismatches_say_which_and_by_how_much(detector, recording):
    q, qd, tau = recording["q"][0], recording["qd"][0], recording["tau"][0]
    with pytest.raises(ValueError, match=r"q: 2 joints .* dof = 3: 1 fewer"):
        detector.detect(q[:, :2], qd, tau)
    with pytest.raises(ValueError, match=r"tau: 5 joints .* dof = 3: 2 more"):
        detector.detect(q, qd, torch.zeros(50, 5))
    with pytest.raises(ValueError, match="q and qd must have the same shape"):
        detector.detect(q, qd[:-1], tau)
    with pytest.raises(ValueError, match=r"tau: expected shape \(50, 3\) or \(49, 3\)"):
        detector.detect(q, qd, tau[:-2])
    with pytest.raises(ValueError, match=r"sample period 0.02 s does not match the detector's 0.01 s \(ratio 2"):
        detector.detect(q, qd, tau, dt=0.02)
    t = torch.arange(50, dtype=torch.float64) * 0.01 + 5.0
    detector.detect(q, qd, tau, t=t)  # matches
    with pytest.raises(ValueError, match=r"median interval 0.011 s\) does not match the detector's dt = 0.01 s"):
        detector.detect(q, qd, tau, t=t * 1.1)
    t[31:] += 0.005
    with pytest.raises(ValueError, match=r"interval 30 from 5.3 s to 5.315 s is 0.015 s \(1.5× dt"):
        detector.detect(q, qd, tau, t=t)
    with pytest.raises(ValueError, match=r"t: expected 50 sample times"):
        detector.detect(q, qd, tau, t=t[:10])
    with pytest.raises(ValueError, match="recording too short: 1 sample"):
        detector.detect(q[:1], qd[:1], tau[:1])
    with pytest.raises(ValueError, match=r"expected \(T, dof\) or \(B, T, dof\)"):
        detector.detect(q[None, None], qd[None, None], tau[None, None])
    with pytest.raises(TypeError, match="q: expected real numbers"):
        detector.detect(q.to(torch.complex128), qd, tau)
    with pytest.warns(RuntimeWarning, match="2 pattern\\(s\\), fewer than the 3 consecutive outputs"):
        detector.detect(q[:3], qd[:3], tau[:3])


def test_joint_order_is_checked_against_the_detector():
    d = synthetic_detector(dof=2, joints=(0, 1), n_faults=1, n_centers=10, robot="twolink", seed=1,
                           joint_names=TWOLINK_JOINTS)
    assert d.joint_names == TWOLINK_JOINTS
    x = torch.zeros(5, 2)
    d.detect(x, x, x, joint_names=["shoulder", "elbow"])
    with pytest.raises(ValueError, match=r"joint order differs.*joint columns in the order \[1, 0\]"):
        d.detect(x, x, x, joint_names=["elbow", "shoulder"])
    with pytest.raises(ValueError, match=r"not in the detector: \['wrist'\]"):
        d.detect(x, x, x, joint_names=["shoulder", "wrist"])
    with pytest.raises(ValueError, match="3 names for a detector with dof = 2"):
        d.monitor(joint_names=["a", "b", "c"])
    anonymous = synthetic_detector(dof=2, joints=(0, 1), n_faults=1, n_centers=10, seed=1)
    with pytest.warns(RuntimeWarning, match="stores no joint names"):
        anonymous.detect(x, x, x, joint_names=["a", "b"])


def test_constructor_refuses_inconsistent_detectors(detector):
    args = (detector.residual, detector.rbfn, detector.feature_scale)
    kw = dict(robot="synthetic", dof=3, joints=[0, 2], dt=0.01, faults=["a", "b"], n_consecutive=3)
    Detector(*args, **kw)
    for change, message in [(dict(dt=0.0), r"dt: expected a finite number > 0 \(s, the sample period\)"),
                            (dict(dt=float("nan")), "dt: expected a finite number > 0"),
                            (dict(faults=["a", "a"]), "distinct non-empty"),
                            (dict(joints=[0, 0]), "must be distinct"),
                            (dict(joints=[0, 3]), r"in 0\.\.2"),
                            (dict(robot=""), "non-empty name"),
                            (dict(joint_names=["x", "y"]), "3 distinct names"),
                            (dict(dof=0), "dof: expected an int >= 1"),
                            (dict(n_consecutive=0), "n_consecutive: expected an int >= 1")]:
        with pytest.raises(ValueError, match=message):
            Detector(*args, **{**kw, **change})
    with pytest.raises(ValueError, match="feature_scale must be 4 finite values > 0"):
        Detector(detector.residual, detector.rbfn, torch.tensor([1.0, 0.0, 1.0, 1.0]), **kw)


def test_save_load_round_trip_gives_identical_outputs(detector, recording, tmp_path):
    path = detector.save(tmp_path / "run" / "detector.pt")
    assert [p.name for p in path.parent.iterdir()] == ["detector.pt"]  # no temp file left
    loaded = Detector.load(path, robot="synthetic")
    for name in ("robot", "dof", "joints", "dt", "faults", "n_consecutive", "threshold", "joint_names"):
        assert getattr(loaded, name) == getattr(detector, name)
    a = detector.detect(recording["q"], recording["qd"], recording["tau"])
    b = loaded.detect(recording["q"], recording["qd"], recording["tau"])
    assert torch.equal(a.scores, b.scores) and torch.equal(a.alarms, b.alarms)
    again = Detector.from_dict(loaded.to_dict())
    assert torch.equal(again.features(recording["q"], recording["qd"], recording["tau"]),
                       detector.features(recording["q"], recording["qd"], recording["tau"]))


def test_a_file_without_the_unknown_rules_wait_waits_n(detector):
    data = detector.to_dict()
    data["spec"] = {k: v for k, v in data["spec"].items() if k != "unknown_consecutive"}  # as written before it
    assert Detector.from_dict(data).unknown_consecutive == detector.n_consecutive


def test_load_refuses_missing_corrupt_and_foreign_files(detector, tmp_path):
    with pytest.raises(FileNotFoundError, match="detector file not found"):
        Detector.load(tmp_path / "none.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file at all")
    with pytest.raises(ValueError, match="junk.pt: not a detector file: not a torch archive"):
        Detector.load(junk)
    good = detector.save(tmp_path / "good.pt")
    truncated = tmp_path / "truncated.pt"
    for size in (10, good.stat().st_size // 2, good.stat().st_size - 1):
        truncated.write_bytes(good.read_bytes()[:size])
        with pytest.raises(ValueError, match=r"truncated.pt: not a detector file: truncated \(a torch archive"):
            Detector.load(truncated)
    objects = tmp_path / "objects.pt"
    torch.save({"format": "fdi-detector", "path": Path("x")}, objects)  # a class weights_only refuses
    with pytest.raises(ValueError, match="objects.pt: not a detector file: it holds Python objects") as err:
        Detector.load(objects)
    assert "weights_only" not in str(err.value)
    cases = {
        "foreign": ({"weights": torch.zeros(3)}, "not an fdi detector file"),
        "newer": ({**detector.to_dict(), "version": 3}, "format version 3; this fdi reads version 2"),
        "older": ({**detector.to_dict(), "version": 1}, "format version 1; this fdi reads version 2"),
        "missing": ({k: v for k, v in detector.to_dict().items() if k != "rbfn"}, "field 'rbfn' missing"),
        "inconsistent": ({**detector.to_dict(), "spec": {**detector.spec.to_dict(), "joints": [0]}},
                         "corrupt or inconsistent detector file"),
        "unknown_generator": ({**detector.to_dict(), "residual": {**detector.residual.to_dict(), "kind": "kalman"}},
                              "residual generator 'kalman': this fdi runs"),
    }
    for name, (data, message) in cases.items():
        torch.save(data, tmp_path / f"{name}.pt")
        with pytest.raises(ValueError, match=message):
            Detector.load(tmp_path / f"{name}.pt")
    state = detector.to_dict()
    state["residual"]["state"] = {k: v[:1] if v.dim() else v for k, v in state["residual"]["state"].items()}
    torch.save(state, tmp_path / "shapes.pt")
    with pytest.raises(ValueError, match="shapes.pt: corrupt or inconsistent detector file"):
        Detector.load(tmp_path / "shapes.pt")
    with pytest.raises(ValueError, match="a detector for robot 'synthetic', not 'puma560'"):
        Detector.load(good, robot="puma560")


@pytest.mark.slow  # fresh interpreters importing fdi
def test_import_fdi_is_light_and_detector_is_importable_from_it():
    code = ("import sys, fdi; assert 'lightning' not in sys.modules and 'fdi.detect.detector' not in sys.modules; "
            "from fdi import Detector; from fdi.detect import Monitor, Detection; print(Detector.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "Detector"
