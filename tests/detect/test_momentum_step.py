"""The compiled one-call step of the momentum observer's Monitor (`MomentumStepProgram`) against
`detect`: the same codes, scores to rounding, non-finite samples, every rule, the friction band."""

import hashlib
import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from fdi import residuals, robots
from fdi.detect import momentum_kernel
from fdi.detect.detector import Detector
from fdi.detect.momentum_step import MomentumStepProgram
from fdi.detect.rule import NOT_ASSESSED
from fdi.rbf import fit
from fdi.residuals.friction import FrictionBand
from tests.physics import physics_detector, twolink_runs, urdf_tree_momentum_detector
from tests.tolerances import ROUNDING, assert_clear_of_threshold, threshold_between


@pytest.fixture(scope="module")
def runs():
    return twolink_runs()


def with_nonfinite(runs):
    q, qd, tau = runs.q.clone(), runs.qd.clone(), runs.tau.clone()
    qd[2, 40, 0] = math.nan   # a dropped velocity: two patterns not assessed, then the observer restarts
    tau[0, 25, 1] = math.nan  # a dropped torque: the pattern it drives is not assessed
    q[1, 10:13, 1] = math.inf  # a burst
    return q, qd, tau


def assert_steps_as_detect(d: Detector, q, qd, tau) -> torch.Tensor:
    """Every step of d's Monitor on each run gives detect's code and scores; returns the codes."""
    batch = d.detect(q, qd, tau)
    assert_clear_of_threshold(batch.scores, d.threshold)  # so exact equality is meaningful
    monitor = d.monitor()
    assert type(monitor._program) is MomentumStepProgram
    for b in range(q.shape[0]):
        monitor.reset()
        assert monitor.step(q[b, 0], qd[b, 0], tau[b, 0]) == 0
        for t in range(1, q.shape[1]):
            before = monitor.run_lengths
            code = monitor.step(q[b, t], qd[b, t], tau[b, min(t, tau.shape[1] - 1)])
            assert code == int(batch.alarms[b, t - 1]), (b, t)
            if code == NOT_ASSESSED:
                assert monitor.run_lengths == before and bool(monitor.scores.isnan().all())
            else:
                torch.testing.assert_close(monitor.scores, batch.scores[b, t - 1], rtol=0, atol=ROUNDING)
        assert monitor.not_assessed == int(batch.not_assessed[b].sum())
        assert monitor.samples == q.shape[1]
    return batch.alarms


@pytest.mark.parametrize("rule", ["catalogue", "unknown_rule", "residual_gate"])
@pytest.mark.parametrize("kind", ["momentum", "momentum_band"])
def test_the_compiled_step_decides_as_detect(kind, rule, runs):
    d = physics_detector(kind, runs, rule)
    alarms = assert_steps_as_detect(d, *with_nonfinite(runs))
    assert bool((alarms > 0).any()) and int((alarms == NOT_ASSESSED).sum()) == 7
    if rule == "unknown_rule":
        assert bool((alarms > len(d.faults)).any())


def test_one_monitored_joint_gaussian_units_band_scale_gate_and_unknown_rule(runs):
    """The monitored joint a subset of the arm's (joint 1 of 2), exp units with an output offset, the
    band's scale mode, the residual gate and the unknown-fault rule at once."""
    arm = robots.load("twolink")
    band = FrictionBand("scale", rest=(1.5,), motion=(0.5,), velocity=0.2)
    generator = residuals.MomentumResidual([1], arm, dt=0.01, gain=30.0, friction_band=band)
    scale = torch.ones(2, dtype=torch.float64)
    X = generator.features(runs.q, runs.qd, runs.tau, scale).reshape(-1, 2)
    keep = torch.isfinite(X).all(-1)
    Y = torch.nn.functional.one_hot(runs.labels.reshape(-1), 3)[:, 1:].double()
    Y[:, 1] = 0.0  # the torque bias outside what the RBFN learned: for the unknown-fault rule
    rbfn = fit(X[keep], Y[keep], X[keep].std(0), method="grr", centers=X[keep][::9], basis="gaussian", bias=True)
    d = Detector(generator, rbfn, scale, robot="twolink", dof=2, joints=[1], dt=0.01,
                 faults=list(runs.fault_names[1:]), n_consecutive=2)
    novelty = d.detect(runs.q, runs.qd, runs.tau).novelty
    d = Detector(generator, rbfn, scale, replace(d.spec, residual_gate=threshold_between(novelty, 0.2, 0.5),
                                                 unknown_threshold=threshold_between(novelty, 0.6, 0.8),
                                                 unknown_consecutive=4))  # the unknown rule waits longer than N
    q, qd, tau = with_nonfinite(runs)
    q[0, 33, 0] = math.nan  # an unmonitored joint: the observer's dynamics read it
    alarms = assert_steps_as_detect(d, q, qd, tau)
    assert bool((alarms > 0).any()) and bool((alarms > len(d.faults)).any())


def test_the_kernel_is_keyed_by_the_dynamics_source():
    """numba's disk cache hashes a kernel's closure, not the files it calls into: the step closes
    over a digest of fdi/robots/kernels.py, so an edit there compiles it anew."""
    source = Path(momentum_kernel.kernels.__file__).read_bytes()
    digest = int.from_bytes(hashlib.sha256(source).digest()[:7], "little")
    assert [c.cell_contents for c in momentum_kernel.step.py_func.__closure__] == [digest]


def test_the_compiled_step_on_a_urdf_tree():
    d, q, qd, tau = urdf_tree_momentum_detector()
    q[3, 20, 6] = math.nan  # an unmonitored joint: the observer's dynamics read it
    qd[1, 30, 2] = math.nan
    alarms = assert_steps_as_detect(d, q, qd, tau)
    assert bool((alarms == 1).any()) and bool((alarms == 2).any()) and int((alarms == NOT_ASSESSED).sum()) == 4
