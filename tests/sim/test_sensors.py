"""The measurement chain (fdi.sim.sensors): each element against its closed form, through `simulate`
and the split configs; the defaults keep the Gaussian noise's draws."""

import math
import warnings
from dataclasses import replace

import pytest
import torch

from fdi import datasets, robots, sim
from fdi.sim.sensors import lag_factor
from fdi.datasets.splits import ConfigError

DT = 0.01
ARM = robots.load("twolink")


def runs_of(sensors=sim.Sensors(), noise=sim.Noise(), batch=3, samples=40, seed=0, **kw):
    ref = sim.Quintic(ARM.poses["start"].expand(batch, 2), ARM.poses["end"].expand(batch, 2), 0.5)
    faults = [sim.LockedJoint(1, 20)] + [None] * (batch - 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # saturation: not what these tests are about
        return sim.simulate(ARM, ref, samples, DT, faults=faults, noise=noise, sensors=sensors, seed=seed, **kw)


def chain_of(sensors, noise=sim.Noise(), batch=4, samples=50, seed=0):
    return sim.SensorChain(ARM, noise, sensors, batch, samples, DT, seed, torch.Generator().manual_seed(seed))


def measure_all(chain, q, qd):
    """The chain's readings of the states (B, T+1, n), sample by sample."""
    out = [chain.measure(q[:, k], qd[:, k]) for k in range(q.shape[1])]
    return torch.stack([o[0] for o in out], 1), torch.stack([o[1] for o in out], 1)


@pytest.fixture(scope="module")
def noisy():
    return runs_of(noise=sim.Noise(q=1e-4, qd=1e-3), seed=7)


def test_defaults_keep_the_gaussian_noise_draws_and_the_settings(noisy):
    # the noise is drawn as before: randn(2, B, n) per sample from the seed's generator, nothing else
    g = torch.Generator().manual_seed(7)
    e = torch.stack([torch.randn(2, 3, 2, generator=g, dtype=torch.float64) for _ in range(41)], 2)
    assert torch.equal(noisy.q, noisy.q_true + 1e-2 * e[0])
    assert torch.equal(noisy.qd, noisy.qd_true + 1e-3 ** 0.5 * e[1])
    off = sim.Sensors(resolution=None, torque_scale=[1.0, 1.0], torque_bias=torch.zeros(3, 2))
    assert off.is_default() and runs_of(sensors=off, noise=sim.Noise(q=1e-4, qd=1e-3), seed=7) == noisy
    assert "sensors" not in noisy.settings   # the cache keys of runs without sensors stay as they were


def test_quantised_positions_are_counts_within_half_a_step():
    r = 2 * math.pi / 2 ** 12
    for noise in (sim.Noise(), sim.Noise(q=1e-6)):
        runs = runs_of(sim.Sensors(resolution=r), noise)
        counts = runs.q / r
        torch.testing.assert_close(counts, counts.round(), rtol=0, atol=1e-9)
        assert torch.equal(runs.qd, runs.qd_true)                       # the velocity is measured, noise-free
    clean = runs_of(sim.Sensors(resolution=[r, 2 * r]))
    step = torch.tensor([r, 2 * r], dtype=torch.float64)
    assert bool(((clean.q - clean.q_true).abs() <= step / 2 * (1 + 1e-9)).all())
    assert (clean.q - clean.q_true).abs().amax((0, 1))[1] > r / 2     # joint 1 has the coarser counts


def test_difference_velocity_is_the_quotient_of_the_recorded_positions():
    runs = runs_of(sim.Sensors(resolution=1e-4, velocity="difference"))
    assert torch.equal(runs.qd[:, 1:], (runs.q[:, 1:] - runs.q[:, :-1]) / DT) and torch.all(runs.qd[:, 0] == 0)
    assert torch.equal(runs_of().q_true, runs.q_true)                  # noise-free feedback: the motion as before
    fed_back = runs_of(sim.Sensors(resolution=1e-4, velocity="difference"), feedback="measured")
    assert torch.equal(fed_back.qd[:, 1:], (fed_back.q[:, 1:] - fed_back.q[:, :-1]) / DT)
    assert not torch.equal(fed_back.q_true, runs.q_true)              # the controller saw the estimate


def test_lowpass_velocity_has_the_first_order_step_response():
    # positions ramping at c rad/s from sample 5: the difference steps from 0 to c at sample 6
    c, k0, cutoff = torch.tensor([0.3, -2.0], dtype=torch.float64), 5, 8.0
    k = torch.arange(51, dtype=torch.float64)
    q = (c * ((k - k0).clamp(min=0) * DT)[:, None]).expand(4, 51, 2)
    _, v = measure_all(chain_of(sim.Sensors(velocity="lowpass", velocity_cutoff=cutoff)), q, torch.zeros_like(q))
    a = math.exp(-2 * math.pi * cutoff * DT)
    expected = c * (1 - a ** (k - k0).clamp(min=0))[:, None]   # sampled 1 − exp(−2π·f_c·t), DC gain 1
    torch.testing.assert_close(v, expected.expand_as(v), rtol=0, atol=1e-12)
    assert lag_factor(cutoff, DT) == a and (v[:, -1] - c).abs().max() < 1e-4


def test_torque_sensor_has_gain_bias_and_first_order_lag():
    scale, bias = torch.tensor([1.03, 0.96], dtype=torch.float64), torch.tensor([0.5, -0.2], dtype=torch.float64)
    bandwidth = 5.0
    chain = chain_of(sim.Sensors(torque_scale=scale, torque_bias=bias, torque_bandwidth=bandwidth))
    t = torch.arange(300, dtype=torch.float64)
    step = torch.where(t >= 5, 2.0, 0.0).double()[None, :, None].expand(4, 300, 2)
    a = math.exp(-2 * math.pi * bandwidth * DT)
    # the lag's output at the end of interval t: 2·(1 − exp(−2π·f·(t − 4)·Δt)) after the step at 5
    lagged = 2 * (1 - a ** (t - 4).clamp(min=0))
    expected = (scale * lagged[:, None] + bias).expand(4, 300, 2)
    torch.testing.assert_close(chain.torque(step), expected, rtol=0, atol=1e-12)
    constant = torch.full((4, 300, 2), 2.0, dtype=torch.float64)   # a settled command: DC gain k_scale, offset bias
    torch.testing.assert_close(chain.torque(constant)[:, -1], (2 * scale + bias).expand(4, 2), rtol=0, atol=1e-12)
    # through simulate, per-run factors: the recorded torque is the scaled command, the motion unchanged
    per_run = torch.tensor([[1.02, 0.97], [0.99, 1.01], [1.0, 1.03]], dtype=torch.float64)
    plain, sensed = runs_of(), runs_of(sim.Sensors(torque_scale=per_run, torque_bias=[0.1, -0.3]))
    assert torch.equal(sensed.q_true, plain.q_true)
    offset = torch.tensor([0.1, -0.3], dtype=torch.float64)
    torch.testing.assert_close(sensed.tau, per_run[:, None] * plain.tau + offset, rtol=0, atol=1e-12)
    assert sensed.settings["sensors"]["torque_scale"] == per_run.tolist()


def test_jitter_reads_the_state_early_and_is_uniform():
    J = 4e-3
    chain = chain_of(sim.Sensors(jitter=J), batch=200, samples=100)
    c = torch.randn(4, 200, 1, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    motion = lambda t: (c[0] + c[1] * t + c[2] * t ** 2 + c[3] * t ** 3, c[1] + 2 * c[2] * t + 3 * c[3] * t ** 2)
    t = (torch.arange(101, dtype=torch.float64) * DT)[None, :, None]
    q, qd = measure_all(chain, *motion(t.expand(200, 101, 1)))
    q_early, qd_early = motion(t - chain.offsets[:, :, None])    # sample 0 aside: the arm rests before it
    torch.testing.assert_close(q[:, 1:], q_early[:, 1:], rtol=0, atol=1e-12)       # cubic: Hermite is exact
    torch.testing.assert_close(qd[:, 1:], qd_early[:, 1:], rtol=0, atol=1e-10)
    e = chain.offsets.flatten()
    N = e.numel()   # U(0, J): mean J/2, variance J²/12, within 5 standard errors
    assert 0 <= e.min() and e.max() < J
    assert abs(e.mean() - J / 2) < 5 * J / math.sqrt(12 * N)
    assert abs(e.var() / (J ** 2 / 12) - 1) < 5 * math.sqrt(0.8 / N)
    # the jitter has its own stream: the same offsets with the other elements on, the same noise draws
    other = chain_of(sim.Sensors(jitter=J, dropout=0.1, resolution=1e-3), batch=200, samples=100)
    assert torch.equal(other.offsets, chain.offsets)
    # through simulate: the same motion and noise draws, the positions read ε_k early: q − ε·q̇ to O(ε²·q̈)
    noisy, jittered = runs_of(noise=sim.Noise(q=1e-6)), runs_of(sim.Sensors(jitter=J), sim.Noise(q=1e-6))
    assert torch.equal(jittered.q_true, noisy.q_true)
    offsets = chain_of(sim.Sensors(jitter=J), batch=3, samples=40).offsets[1:, :, None]   # the fault-free runs
    qd, qdd = noisy.qd_true[1:], (noisy.qd_true[1:, 1:] - noisy.qd_true[1:, :-1]).abs().max() / DT
    lead = jittered.q[1:] - noisy.q[1:]
    assert bool(((lead + offsets * qd).abs() <= J ** 2 * qdd).all()) and (offsets * qd).abs().max() > 10 * J ** 2 * qdd


def test_dropped_samples_are_nan_at_the_drawn_places():
    sensors = sim.Sensors(dropout=0.1)
    runs, plain = runs_of(sensors, batch=20, samples=100, seed=3), runs_of(batch=20, samples=100, seed=3)
    dropped = chain_of(sensors, batch=20, samples=100, seed=3).dropped   # the draws of simulate's seed
    assert torch.equal(runs.q.isnan(), dropped[:, :, None].expand_as(runs.q)) and 150 < int(dropped.sum()) < 250
    assert torch.equal(runs.qd.isnan(), runs.q.isnan()) and torch.equal(runs.tau.isnan(), runs.q.isnan()[:, :-1])
    kept = ~dropped
    assert torch.equal(runs.q[kept], plain.q[kept]) and torch.equal(runs.tau[kept[:, :-1]], plain.tau[kept[:, :-1]])
    assert torch.equal(runs.q_true, plain.q_true)    # the control loop does not lose samples



def test_the_networks_patterns_leave_out_the_dropped_samples():
    from fdi.datasets.patterns import RBFDataModule, mlp_patterns
    runs = runs_of(sim.Sensors(dropout=0.1), batch=3, samples=100, seed=3)   # run 0 with a lock from sample 20
    lost = runs.q.isnan().any(-1)
    finite = ~(lost[:, :-1] | lost[:, 1:])       # a pattern reads samples t and t+1 (τ of t)
    x, y = mlp_patterns(runs[1:], [0, 1])
    assert len(x) == int(finite[1:].sum()) < 200 and torch.isfinite(x).all() and torch.isfinite(y).all()
    torch.testing.assert_close(y, runs.qd[1:, 1:][finite[1:]].float())
    dm = RBFDataModule(lambda q, qd, tau: torch.cat([qd[:, 1:], tau], -1), runs, runs, n_faults=1)
    x, target, labels = dm.train_set.tensors
    assert len(x) == int(finite.sum()) and torch.isfinite(x).all()
    assert torch.equal(labels, runs.labels[finite]) and torch.equal(target[:, 0], (labels == 1).double())

def test_bad_sensor_settings_are_named():
    cases = [(dict(velocity="spline"), "sensors.velocity: expected one of"),
             (dict(velocity="lowpass"), r"sensors.velocity_cutoff: velocity='lowpass' needs the filter's cut-off"),
             (dict(velocity_cutoff=5.0), r"sensors.velocity_cutoff: a cut-off goes with velocity='lowpass' only, got "
                                         r"velocity_cutoff=5.0 with velocity='measured'"),
             (dict(resolution=-1e-3), r"sensors.resolution: expected counts of > 0 rad, got \[-0.001, -0.001\]"),
             (dict(resolution=[1e-3] * 3), r"sensors.resolution: expected one of the shapes .* got \(3,\)"),
             (dict(torque_scale=0.0), "sensors.torque_scale: expected factors > 0"),
             (dict(torque_bias=[math.nan, 0.0]), "sensors.torque_bias: expected finite values"),
             (dict(torque_bandwidth=0), "sensors.torque_bandwidth: expected a finite number > 0 .Hz., got 0"),
             (dict(jitter=0.01), r"sensors.jitter: expected a latency below the sample period 0.01 s, got 0.01"),
             (dict(dropout=1.0), r"sensors.dropout: expected a probability in \[0, 1\), got 1.0")]
    for kw, message in cases:
        with pytest.raises(ValueError, match=message):
            runs_of(sim.Sensors(**kw), samples=21)
    with pytest.raises(ValueError, match=r"noise.qd: a velocity derived from the encoder .* got \[0.001, 0.001\]"):
        runs_of(sim.Sensors(velocity="difference"), sim.Noise(qd=1e-3), samples=21)


# ------------------------------------------------------------------------------ split configs
def config(**split):
    return {"name": "twolink", "dt": DT, "reference": {"duration": 2.0, "margin": 0.2, "min_displacement": 0.5},
            "noise": {"q": 1e-6, "qd": 1e-4}, "controller": {"kp": 100.0, "kd": 20.0},
            "faults": [{"type": "locked", "joint": 0}],
            "data": {"test": {"trajectories": 3, "samples": 20, "window": 20, "conditions": ["locked_joint0", "none"],
                              "onset": 5, **split}}}


def test_split_draws_the_torque_sensor_per_trajectory_from_its_own_stream():
    sensors = {"torque_scale": [0.97, 1.03], "torque_bias": [-0.5, 0.5], "resolution": 1e-4, "jitter": 1e-3}
    plain, sensed = datasets.make_split(config(), "test", seed=2), datasets.make_split(config(sensors=sensors), "test", seed=2)
    assert torch.equal(sensed.q_true, plain.q_true) and "sensors" not in plain.settings
    scale = torch.tensor(sensed.settings["sensors"]["torque_scale"])
    bias = torch.tensor(sensed.settings["sensors"]["torque_bias"])
    assert scale.shape == (6, 2) and bool(((scale >= 0.97) & (scale <= 1.03)).all()) and bias.abs().max() <= 0.5
    assert torch.equal(scale[:3], scale[3:]) and torch.equal(bias[:3], bias[3:])   # a trajectory's arm, both conditions
    assert len(set(scale.flatten().tolist())) == 6
    robot_level = datasets.make_split({**config(), "sensors": sensors}, "test", seed=2)
    assert robot_level == replace(sensed, settings=robot_level.settings)   # the same draws from either level
    only_scale = datasets.make_split(config(sensors={"torque_scale": [0.97, 1.03]}), "test", seed=2)
    assert only_scale.settings["sensors"]["torque_scale"] == sensed.settings["sensors"]["torque_scale"]


@pytest.mark.parametrize("sensors, message", [
    ({"gain": 1.0}, r"data.test.sensors: unknown field\(s\) \['gain'\]"),
    ({"torque_scale": [1.03, 0.97]}, r"data.test.sensors.torque_scale: needs 0.0 <= lo <= hi, got \[1.03, 0.97\]"),
    ({"torque_bias": "big"}, r"data.test.sensors.torque_bias: expected a number or \[lo, hi\], got 'big'"),
    ({"velocity": "difference"}, r"noise.qd: a velocity derived from the encoder"),
    ({"jitter": 0.02}, r"data.test.sensors.jitter: expected a latency below the sample period 0.01 s, got 0.02"),
    ({"dropout": -0.1}, r"data.test.sensors.dropout: expected a finite number >= 0, got -0.1"),
])
def test_split_sensor_config_errors_name_the_field(sensors, message):
    with pytest.raises(ConfigError, match=message):
        datasets.make_split(config(sensors=sensors), "test")


def test_sensor_settings_key_the_cache(tmp_path):
    sensors = sim.Sensors(resolution=1e-4, torque_bias=[0.2, 0.0], dropout=0.05)
    first = runs_of(sensors, samples=25, cache_dir=tmp_path)
    assert runs_of(sensors, samples=25, cache_dir=tmp_path) == first and len(list(tmp_path.iterdir())) == 1
    other = runs_of(replace(sensors, torque_bias=[0.3, 0.0]), samples=25, cache_dir=tmp_path)
    assert len(list(tmp_path.iterdir())) == 2 and not torch.equal(other.tau.nan_to_num(), first.tau.nan_to_num())


def test_the_fault_free_residual_rms_leaves_out_the_dropped_samples():
    from fdi.pipeline import residual_rms
    residual = torch.tensor([[[3.0, 1.0], [math.nan, math.nan], [4.0, 1.0], [9.0, 9.0]]], dtype=torch.float64)
    assert residual_rms(residual, torch.tensor([[0, 0, 0, 1]])) == pytest.approx([12.5 ** 0.5, 1.0], rel=1e-12)
