"""The model-based generators one sample at a time (`Monitor`) give the batched detector's
residuals, scores and decisions, non-finite samples included."""

import math
import warnings

import pytest
import torch

from fdi import residuals, robots, sim
from fdi.detect.detector import Detector
from fdi.rbf import fit
from fdi.residuals.friction import FrictionBand
from fdi.residuals.mlp_network import ResidualMLP
from tests.tolerances import ROUNDING, assert_clear_of_threshold, threshold_between

# the stream runs the batched code on one pattern at a time (other kernels): scores agree to rounding
TOL = dict(rtol=0, atol=ROUNDING)


@pytest.fixture(scope="module")
def runs():
    arm = robots.load("twolink")
    start, goal = arm.poses["start"][None].expand(3, -1), arm.poses["end"][None].expand(3, -1)
    with warnings.catch_warnings():  # a locked joint may saturate the controller: not what is tested here
        warnings.simplefilter("ignore", UserWarning)
        return sim.simulate(arm, sim.Quintic(start=start, goal=goal, duration=0.6), samples=60, dt=0.01,
                            faults=[None, sim.LockedJoint(1, start=30), sim.TorqueBias(0, start=20, bias=3.0)])


def generator_of(kind: str, arm: robots.Robot, runs) -> residuals.ResidualGenerator:
    if kind == "model":
        return residuals.ModelResidual([0, 1], arm, dt=0.01)
    if kind == "momentum":
        return residuals.MomentumResidual([0, 1], arm, dt=0.01, gain=30.0)
    if kind == "momentum_band":   # the friction band's deadzone near rest, at these runs' residual scale
        band = FrictionBand("deadzone", rest=(2.0, 0.5), motion=(1.0, 1.0), velocity=0.2)
        return residuals.MomentumResidual([0, 1], arm, dt=0.01, gain=30.0, friction_band=band)
    torch.manual_seed(0)  # an untrained correction: what is tested is that both paths compute it alike
    mlp = ResidualMLP(2, hidden=5, predict_increment=False)
    fault_free = runs.labels[0] == 0
    x = torch.cat([runs.q[0, :-1], runs.qd[0, :-1], runs.tau[0]], -1)[fault_free]
    mlp.fit_normalization(x.float(), 0.1 * runs.qd[0, 1:][fault_free].float())
    return residuals.HybridResidual([0, 1], arm, dt=0.01, mlp=mlp.eval())


def detector_of(kind: str, rule: str, runs) -> Detector:
    """A two-link detector with generator `kind`, its RBFN fitted on `runs`' features; `rule`:
    "catalogue", "unknown_rule" (the torque bias left out of the RBFN's targets) or "residual_gate"."""
    unknown = rule == "unknown_rule"
    arm = robots.load("twolink")
    generator = generator_of(kind, arm, runs)
    scale = torch.ones(4, dtype=torch.float64)
    X = generator.features(runs.q, runs.qd, runs.tau, scale).reshape(-1, 4)
    labels = runs.labels.reshape(-1)
    keep = torch.isfinite(X).all(-1)
    Y = torch.nn.functional.one_hot(labels, 3)[:, 1:].double()
    if unknown:  # the torque bias as a fault outside what the RBFN learned: the rule must catch it
        Y[:, 1] = 0.0
    radii = X[keep].std(0)
    rbfn = fit(X[keep], Y[keep], radii, method="grr", centers=X[keep][::7])
    return Detector(generator, rbfn, scale, robot="twolink", dof=2, joints=[0, 1], dt=0.01,
                    faults=list(runs.fault_names[1:]), n_consecutive=2,
                    unknown_threshold=threshold_between(X[keep][:, :2].abs(), 0.8, 0.95) if unknown else None,
                    residual_gate=threshold_between(X[keep][:, :2].abs().amax(-1), 0.3, 0.7)
                    if rule == "residual_gate" else None)


@pytest.mark.parametrize("rule", ["catalogue", "unknown_rule", "residual_gate"])
@pytest.mark.parametrize("kind", ["model", "momentum", "momentum_band", "hybrid"])
def test_monitor_matches_detect(kind, rule, runs):
    unknown = rule == "unknown_rule"
    detector = detector_of(kind, rule, runs)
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
    with pytest.raises(ValueError, match="TorchScript program exists for the mlp residual generator only"):
        detector.export("unused.pt")
