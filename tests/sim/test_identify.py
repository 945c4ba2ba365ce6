"""Nominal-model identification: the log-Cholesky map against pinocchio, and the recovery of a
perturbed two-link plant's identifiable parameters from its simulated fault-free runs."""

import numpy as np
import pinocchio as pin
import pytest
import torch

from fdi import robots, sim
from fdi.sim.identify import (Transitions, errors, identify, inertia_log_cholesky, load_parameters,
                              log_cholesky_inertia, save_parameters)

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


@pytest.fixture(scope="module")
def perturbed():
    """A nominal two-link arm with Coulomb friction, the plant with forearm mass and inertia ×1.2
    and friction ×1.3, and noise-free closed-loop runs with torque dither: 6 for the fit, 2 held out."""
    nominal = robots.load("twolink").with_parameters(coulomb=torch.tensor([[0.3, -0.3], [0.1, -0.1]],
                                                                          dtype=torch.float64))
    scale = torch.tensor([1.0, 1.2], dtype=torch.float64)
    plant = nominal.with_parameters(mass=nominal.mass * scale, inertia=nominal.inertia * scale[:, None, None],
                                    viscous=1.3 * nominal.viscous, coulomb=1.3 * nominal.coulomb)
    start, goal = sim.random_motions(nominal, 8, torch.Generator().manual_seed(0), 0.2, 2.0, 0.8)
    runs = sim.simulate(plant, sim.Quintic(start, goal, 3.0), 50, DT, substeps=4, dither=[3.0, 0.6], seed=1,
                        controller=sim.ComputedTorque(nominal, 100.0, 20.0))
    fit_runs, held_out = runs[:6], runs[6:]
    data = Transitions.of_runs(fit_runs.q, fit_runs.qd, fit_runs.tau, fit_runs.labels)
    fit = identify(nominal, data, DT, substeps=4, iterations=60)
    return nominal, plant, fit, Transitions.of_runs(held_out.q, held_out.qd, held_out.tau)


@pytest.mark.slow  # simulates and identifies a plant
def test_identification_recovers_the_perturbed_plant(perturbed):
    nominal, plant, fit, held_out = perturbed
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
    # on held-out runs the identified model predicts the velocities 50× better than the nominal
    assert max(errors(fit.robot, held_out, DT, 4).velocity) < max(errors(nominal, held_out, DT, 4).velocity) / 50
    assert fit.loss[1] < fit.loss[0] / 1000


def test_identified_parameters_round_trip_and_bad_files_are_named(perturbed, tmp_path):
    nominal, _, fit, _ = perturbed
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
