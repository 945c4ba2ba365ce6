"""The friction band (`fdi.residuals.friction`): its closed forms, its fit, and the momentum
observer with it, batched and one sample at a time, and through a detector file."""

import math
import warnings

import numpy as np
import pytest
import torch

from fdi import residuals, robots, sim
from fdi.residuals.friction import FrictionBand, fit_band, pattern_speed


def test_deadzone_and_scale_closed_forms():
    band = FrictionBand("deadzone", rest=(3.0, 1.0), motion=(2.0, 0.5), velocity=0.05)
    r = torch.tensor([[5.0, -0.5], [-4.0, 2.0]], dtype=torch.float64)
    at_rest = torch.zeros_like(r)
    assert band.apply(r, at_rest).tolist() == [[2.0, 0.0], [-1.0, 1.0]]
    fast = torch.full_like(r, 1.0)                 # 20 band velocities: exp(−400), the residual itself
    torch.testing.assert_close(band.apply(r, fast), r, rtol=0, atol=1e-150)
    v = torch.tensor([[0.05, 0.1], [0.0, 0.0]], dtype=torch.float64)   # b = 3/e and 1/e⁴ at the first row
    expected = torch.tensor([5 - 3 / math.e, -0.5 + math.exp(-4)], dtype=torch.float64)   # moved in by b
    torch.testing.assert_close(band.apply(r, v)[0], expected, rtol=1e-15, atol=0)
    scale = FrictionBand("scale", rest=(3.0, 1.0), motion=(2.0, 0.5), velocity=0.05)
    torch.testing.assert_close(scale.apply(r, at_rest), r * torch.tensor([2 / 5, 0.5 / 1.5], dtype=torch.float64))
    for b in (band, scale):                         # the numpy step is the same formula
        np.testing.assert_allclose(b.step(r[0].numpy(), v[0].numpy()), b.apply(r, v)[0].numpy(), rtol=1e-15)


def test_fit_band_takes_the_quantiles_at_rest_and_in_motion():
    g = torch.Generator().manual_seed(0)
    speed = torch.cat([torch.full((500, 1), 0.001), torch.full((500, 1), 0.5)]).expand(-1, 2).contiguous()
    spread = torch.where(speed < 0.01, 10.0, 2.0) * torch.tensor([1.0, 0.5], dtype=torch.float64)
    r = spread * (2 * torch.rand(1000, 2, generator=g, dtype=torch.float64) - 1)
    r[3] = math.nan                                 # skipped
    band = fit_band("deadzone", r, speed, velocity=0.05, quantile=1.0)
    at_rest, moving = r[:500].abs(), r[500:].abs()
    expected_motion = [float(moving[:, j].max()) for j in range(2)]
    expected_rest = [float(at_rest[torch.isfinite(at_rest).all(-1), j].max()) - m for j, m in enumerate(expected_motion)]
    assert band.motion == pytest.approx(expected_motion, rel=1e-15)
    assert band.rest == pytest.approx(expected_rest, rel=1e-15)
    floored = fit_band("deadzone", r, speed, velocity=0.05, quantile=1.0, rest_floor=[100.0, 0.0])
    assert floored.rest == pytest.approx([100.0, expected_rest[1]], rel=1e-15)   # what friction can hold
    with pytest.raises(ValueError, match="joint 0 has 0 fault-free patterns at rest"):
        fit_band("deadzone", r[500:], speed[500:], velocity=0.05)
    with pytest.raises(ValueError, match="friction_band.mode"):
        FrictionBand("clip", (1.0,), (1.0,), 0.05)
    with pytest.raises(ValueError, match="scale mode divides by it"):
        FrictionBand("scale", (1.0,), (0.0,), 0.05)


@pytest.fixture(scope="module")
def sticky_runs():
    """The Puma with stiction, rest-to-rest motions with holds: fault-free and a free-swinging shoulder."""
    arm = robots.load("puma560")
    g = torch.Generator().manual_seed(4)
    start, goal = sim.random_motions(arm, 2, g, 0.2, 0.6)
    waypoints = torch.stack([start, goal], 1).repeat(2, 1, 1)
    ref = sim.Segments(waypoints[:, :2], torch.tensor([[0.3]] * 4, dtype=torch.float64),
                       torch.tensor([[0.8]] * 4, dtype=torch.float64))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return sim.simulate(arm, ref, samples=150, dt=0.01, noise=sim.Noise(q=1e-6, qd=1e-4), coulomb_velocity=0,
                            stick_slip=sim.StickSlip(static=1.4, stribeck_velocity=0.01), joint_stops=True,
                            faults=[None, None, sim.FreeSwinging(1, start=80), None])


def test_the_band_quiets_the_observer_at_rest_and_streams_as_it_batches(sticky_runs, tmp_path):
    runs, arm = sticky_runs, robots.load("puma560")
    observer = residuals.MomentumResidual([0, 1, 2], arm, dt=0.01, gain=100.0)
    raw = observer.residuals(runs.q, runs.qd, runs.tau)
    speed = pattern_speed(runs.qd, slice(0, 3))
    free = (runs.labels == 0).unsqueeze(-1)
    band = fit_band("deadzone", raw.masked_fill(~free, math.nan)[[0, 1, 3]], speed[[0, 1, 3]], velocity=0.05)
    banded = observer.with_friction_band(band)
    out = banded.residuals(runs.q, runs.qd, runs.tau)
    still = (speed < 0.02) & free
    assert out[still].abs().max() < 0.5 * raw[still].abs().max()          # friction at rest is not a fault
    fault = runs.labels[2] != 0
    assert out[2][fault, 1].abs().max() > 0.5 * raw[2][fault, 1].abs().max()   # the falling shoulder still is
    stream = banded.stream()
    for b in range(len(runs.q)):
        stream.reset()
        steps = [stream.step(runs.q[b, t].numpy(), runs.qd[b, t].numpy(), runs.tau[b, min(t, 149)].numpy())
                 for t in range(151)]
        assert steps[0] is None
        np.testing.assert_allclose(np.stack([s.copy() for s in steps[1:]]), out[b].numpy(), rtol=0, atol=1e-9)
    again = residuals.from_dict(banded.to_dict())
    assert again.friction_band == band
    assert torch.equal(again.residuals(runs.q, runs.qd, runs.tau), out)
