"""Nominal-model identification: the log-Cholesky map against pinocchio, and the recovery of a
perturbed two-link plant's identifiable parameters from its simulated fault-free runs."""

import numpy as np
import pinocchio as pin
import pytest
import torch

from fdi import robots, sim
from fdi.datasets.identification import (Errors, Transitions, compare, identify, inertia_log_cholesky, load_parameters,
                              log_cholesky_inertia, save_parameters, split_held_out)

DT, L1 = 0.01, 0.5  # the two-link arm's sample period and upper-arm length (m)


def test_log_cholesky_matches_pinocchio_and_inverts():
    theta = torch.randn(5, 10, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    mass, com, inertia = log_cholesky_inertia(theta)
    for i in range(5):
        ref = pin.LogCholeskyParameters(theta[i].numpy()).toInertia()
        assert mass[i].item() == pytest.approx(ref.mass, rel=1e-13)
        np.testing.assert_allclose(com[i].numpy(), ref.lever, rtol=0, atol=1e-13)
        np.testing.assert_allclose(inertia[i].numpy(), ref.inertia, rtol=1e-12, atol=1e-12)
        moments = np.linalg.eigvalsh(ref.inertia)  # physical: positive, triangle inequality
        assert moments.min() > 0 and moments[0] + moments[1] >= moments[2]
    again, projected = inertia_log_cholesky(mass, com, inertia)
    torch.testing.assert_close(again, theta, rtol=1e-10, atol=1e-10)
    assert projected == []


def test_a_body_violating_the_triangle_inequality_starts_from_the_nearest_physical_one():
    # Corke's Puma link 1: no mass, inertia diag(0, 0, 0.35); about its joint axis it keeps 0.35
    mass, com = torch.zeros(1, dtype=torch.float64), torch.zeros(1, 3, dtype=torch.float64)
    inertia = torch.diag(torch.tensor([0.0, 0.0, 0.35], dtype=torch.float64))[None]
    theta, projected = inertia_log_cholesky(mass, com, inertia)
    assert projected == [0]
    m, _, I = log_cholesky_inertia(theta)
    assert 0 < m.item() < 1e-6 and I[0, 2, 2].item() == pytest.approx(0.35, rel=1e-5)


def base_parameters(r: robots.Robot) -> torch.Tensor:
    """The planar two-link arm's identifiable inertial combinations (closed form): I1 + m2·l1² + Ia1,
    m1·c1x + m2·l1, m1·c1y, I2, m2·c2x, m2·c2y, Ia2 (I about each joint axis at its frame origin)."""
    m, c, I = r.mass, r.com, r.inertia
    axis = I[:, 2, 2] + m * (c[:, 0] ** 2 + c[:, 1] ** 2)
    return torch.stack([axis[0] + m[1] * L1 ** 2 + r.armature[0], m[0] * c[0, 0] + m[1] * L1, m[0] * c[0, 1],
                        axis[1], m[1] * c[1, 0], m[1] * c[1, 1], r.armature[1]])


def nominal_and_plant() -> tuple[robots.Robot, robots.Robot]:
    """A nominal two-link arm with Coulomb friction, and the plant: forearm mass and inertia ×1.2,
    friction ×1.3."""
    nominal = robots.load("twolink").with_parameters(coulomb=torch.tensor([[0.3, -0.3], [0.1, -0.1]],
                                                                          dtype=torch.float64))
    scale = torch.tensor([1.0, 1.2], dtype=torch.float64)
    plant = nominal.with_parameters(mass=nominal.mass * scale, inertia=nominal.inertia * scale[:, None, None],
                                    viscous=1.3 * nominal.viscous, coulomb=1.3 * nominal.coulomb)
    return nominal, plant


def identified(runs: int, samples: int, iterations: int):
    """(nominal, plant, identification) from `runs` noise-free closed-loop runs of the plant with
    torque dither."""
    nominal, plant = nominal_and_plant()
    start, goal = sim.random_motions(nominal, runs, torch.Generator().manual_seed(0), 0.2, 2.0, 0.8)
    data = sim.simulate(plant, sim.Quintic(start, goal, 3.0), samples, DT, substeps=4, dither=[3.0, 0.6], seed=1,
                        controller=sim.ComputedTorque(nominal, 100.0, 20.0))
    fit = identify(nominal, Transitions.of_runs(data.q, data.qd, data.tau, data.labels), DT, substeps=4,
                   iterations=iterations)
    return nominal, plant, fit


@pytest.fixture(scope="module")
def perturbed():
    """The plant identified from 8 runs (6 fitted, 2 held out) in up to 60 iterations."""
    return identified(8, 50, 60)


@pytest.mark.slow  # simulates and identifies a plant
def test_identification_recovers_the_perturbed_plant(perturbed):
    nominal, plant, fit = perturbed
    true, found, before = base_parameters(plant), base_parameters(fit.robot), base_parameters(nominal)
    # the identifiable inertial combinations: within 1e-3 (kg·m², kg·m), where the nominal is off
    # by up to 0.1; the unidentifiable ones (m2 alone, the out-of-plane inertia) are not asserted
    assert (found - true).abs().max().item() < 1e-3 < 0.01 < (before - true).abs().max().item()
    torch.testing.assert_close(fit.robot.coulomb, plant.coulomb, rtol=0.03, atol=0)
    torch.testing.assert_close(fit.robot.viscous, plant.viscous, rtol=0.25, atol=0)
    assert bool((fit.robot.mass > 0).all())
    for inertia in fit.robot.inertia:
        moments = torch.linalg.eigvalsh(inertia)
        assert moments.min() > 0 and moments[0] + moments[1] >= moments[2]
    # on the held-out runs the identified model predicts the velocities 50× better than the nominal,
    # the torques 10× better: accepted, and the model to use
    assert fit.held_out == "2 of 8 runs held out"
    assert max(fit.heldout_after.velocity) < max(fit.heldout_before.velocity) / 50
    assert max(fit.heldout_after.torque) < min(fit.heldout_before.torque) / 10
    assert fit.accepted and fit.reason is None and fit.model is fit.robot
    assert fit.loss[1] < fit.loss[0] / 1000


def test_a_search_that_reaches_non_finite_parameters_keeps_its_best_finite_iterate(monkeypatch, caplog):
    """On some recordings L-BFGS's line search steps to a mass e^{2α} that overflows: the fit goes on
    from its best finite iterate to the held-out check, with a warning, instead of failing."""
    import fdi.datasets.identification as identification
    predict, heaviest = identification.predict_velocity, 1.05 * nominal_and_plant()[0].mass

    def overflowing(plant, *args):  # NaN beyond 1.05 × the nominal masses, as an overflowed model's
        out = predict(plant, *args)
        return out * torch.nan if bool((plant.robot.mass > heaviest).any()) else out
    monkeypatch.setattr(identification, "predict_velocity", overflowing)
    with caplog.at_level("WARNING", logger="fdi.datasets.identification"):
        _, _, fit = identified(2, 10, 20)
    assert "reached non-finite parameters or objective" in caplog.text
    assert all(bool(torch.isfinite(v).all()) for v in fit.robot.parameters.values())
    assert np.isfinite(fit.loss).all() and fit.loss[1] <= fit.loss[0]


@pytest.fixture(scope="module")
def short_fit():
    """The plant identified from 2 short runs in a few iterations: a file's round trip needs an
    accepted identification, not an accurate one."""
    return identified(2, 10, 5)


def test_identified_parameters_round_trip_and_bad_files_are_named(short_fit, tmp_path):
    nominal, _, fit = short_fit
    assert fit.accepted  # the file holds identified parameters, not the nominal ones
    path = save_parameters(tmp_path / "identified.json", fit, recording="test")
    loaded = load_parameters(path, nominal)
    for name, value in fit.robot.parameters.items():
        torch.testing.assert_close(getattr(loaded, name), value, rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"identified for joints \['shoulder', 'elbow'\], the robot 'puma560'"):
        load_parameters(path, robots.load("puma560"))
    (tmp_path / "other.json").write_text('{"format": "something"}')
    with pytest.raises(ValueError, match="other.json: not an fdi-identified-model file"):
        load_parameters(tmp_path / "other.json", nominal)
    with pytest.raises(FileNotFoundError, match="identified model not found"):
        load_parameters(tmp_path / "missing.json", nominal)


def transitions(runs: int, intervals: int, groups=None) -> Transitions:
    """Runs of (intervals + 1) states whose q holds the run's index and the interval's time."""
    q = [torch.stack([torch.full((intervals + 1,), float(b)), torch.arange(intervals + 1.0)], -1) for b in range(runs)]
    return Transitions.of_runs(q, q, [x[:-1] for x in q], groups=groups)


def test_whole_runs_are_held_out_and_the_windows_of_a_recorded_run_stay_together():
    fit, held, rule = split_held_out(transitions(8, 5), seed=3)
    assert rule == "2 of 8 runs held out" and len(held) == 10 and len(fit) == 30
    assert set(held.q[:, 0].tolist()).isdisjoint(fit.q[:, 0].tolist())
    assert split_held_out(transitions(8, 5), seed=3)[1].q.tolist() == held.q.tolist()  # seeded
    # 8 windows of 4 recorded runs: 1 run (both its windows) held out
    fit, held, rule = split_held_out(transitions(8, 5, groups=[0, 0, 1, 1, 2, 2, 3, 3]), seed=3)
    assert rule == "1 of 4 runs held out" and sorted(set(held.q[:, 0].tolist())) in ([0, 1], [2, 3], [4, 5], [6, 7])


def test_a_single_run_holds_out_a_contiguous_block_of_time():
    fit, held, rule = split_held_out(transitions(1, 40), seed=1)
    times = held.q[:, 1]
    assert rule.endswith("of 4 of the run held out") and len(held) == 10 and len(fit) == 30
    assert torch.equal(times, torch.arange(times[0].item(), times[0].item() + 10))
    with pytest.raises(ValueError, match=r"7 fault-free sample intervals in one run, too few to hold out one of 4 "
                                         r"blocks of time \(needs at least 8\)"):
        split_held_out(transitions(1, 7))


def test_the_check_names_the_worst_joint_and_quantity_with_both_figures():
    nominal = Errors(velocity=[0.01, 0.02], torque=[13.5, 2.0])
    assert compare(nominal, Errors(velocity=[0.005, 0.0209], torque=[10.0, 2.09]), ["waist", "elbow"]) is None
    reason = compare(nominal, Errors(velocity=[0.005, 0.022], torque=[2102.0, 2.0]), ["waist", "elbow"])
    assert reason == ("joint 'waist': held-out torque rms error 2102 N·m with the identified model against 13.5 N·m "
                      "with the nominal one (156×, tolerance 1.05×); also worse: 'elbow' one-step velocity 1.1×")
