"""The integrator and the faulty plant against independent references: pinocchio's ABA (and its
reduced model for locked joints) integrated by solve_ivp at 1e-12, closed-form two-link energy."""

import functools
import math

import numpy as np
import pytest
import torch

from fdi import sim
from fdi.sim.faults import Schedule
from tests.robots.support import assert_rel
from tests.sim.support import DT, SUBSTEPS, TOL, Reference, as_np, friction_torque, load
from tests.tolerances import REORDERED_RTOL, ROUNDING

STATES = {  # two initial states per robot: at rest, and moving
    "twolink": ([[0.3, 0.5], [1.2, -0.8]], [[0.0, 0.0], [1.0, -2.0]]),
    "puma560": ([[0.3, 0.8, -2.0, 0.4, 0.6, 0.2], [-0.5, 1.2, -1.0, 1.0, -0.5, 2.0]],
                [[0.0] * 6, [0.5, -0.5, 1.0, -1.0, 2.0, -2.0]]),
}
SECOND = 100  # samples in 1 s
# What the configs (conf/robot/*.yaml, `substeps`), the README and fdi/sim/plant.py claim for 1 s of
# free fall at the configs' RK4 step (2.5 ms): max |q − q_ref| (rad) against solve_ivp at 1e-12.
# Measured: two-link 3.3e-7 (5.8e-7 with its viscous friction, up to 35 rad/s), Puma 2.4e-10
# (frictionless) and 4.9e-8 (smoothed Coulomb): RK4 truncation, the same on every CPU and BLAS.
CLAIMED_ACCURACY = {("twolink", False): 6e-7, ("twolink", True): 6e-7, ("puma560", False): 3e-10,
                    ("puma560", True): 5e-8}


@functools.lru_cache(maxsize=None)
def free_motion(name: str, friction: bool):
    """1 s of zero-torque motion from both states, with the configs' dt and substeps."""
    robot = load(name, friction)
    q0, qd0 = (torch.tensor(x, dtype=torch.float64) for x in STATES[name])
    tau = torch.zeros(len(q0), SECOND, robot.dof, dtype=torch.float64)
    q, qd = sim.rollout(robot, q0, qd0, tau, DT, substeps=SUBSTEPS, check_limits=False)
    return robot, q0, qd0, q, qd


@pytest.mark.parametrize("friction", [False, True], ids=["frictionless", "smoothed_coulomb"])
@pytest.mark.parametrize("name", list(STATES))
def test_free_motion_matches_tight_solve_ivp(name, friction):
    robot, q0, qd0, q, qd = free_motion(name, friction)
    ref = Reference(name, robot)
    times = np.arange(SECOND + 1) * DT
    for b in range(len(q0)):
        torque = (lambda q_, qd_: -friction_torque(robot, qd_)) if friction else (lambda q_, qd_: 0 * qd_)
        q_ref, qd_ref = ref.integrate(as_np(q0[b]), as_np(qd0[b]), times, torque)
        err = np.abs(as_np(q[b]) - q_ref).max()
        bound = CLAIMED_ACCURACY[name, friction]
        assert err <= bound, f"{name} state {b}: max |q − q_ref| = {err:.2e} rad over 1 s, claimed {bound:g}"
        # velocities (what the residual MLP predicts): 1e-5 relative to their scale (up to 35 rad/s
        # here); the stiff smoothed Coulomb term through rest is the worst case
        speed = max(1.0, np.abs(qd_ref).max())
        assert np.abs(as_np(qd[b]) - qd_ref).max() <= 10 * TOL * speed
        assert np.abs(q_ref[-1] - q_ref[0]).max() > 0.3, "the test motion should move"


def twolink_energy(q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(kinetic, potential): docs/REFERENCE.md section 3's closed form with the URDF's rods (no
    armature), g = 9.81 along −y."""
    m1, l1, lc1, I1 = 2.0, 0.5, 0.25, 0.04197916666666667
    m2, lc2, I2 = 1.0, 0.2, 0.013433333333333337
    c2 = np.cos(q[..., 1])
    M11 = m1 * lc1 ** 2 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * c2) + I1 + I2
    M12 = m2 * (lc2 ** 2 + l1 * lc2 * c2) + I2
    M22 = m2 * lc2 ** 2 + I2
    kinetic = 0.5 * (M11 * qd[..., 0] ** 2 + 2 * M12 * qd[..., 0] * qd[..., 1] + M22 * qd[..., 1] ** 2)
    potential = 9.81 * ((m1 * lc1 + m2 * l1) * np.sin(q[..., 0]) + m2 * lc2 * np.sin(q[..., 0] + q[..., 1]))
    return kinetic, potential


@pytest.mark.parametrize("name", list(STATES))
def test_energy_conserved_in_frictionless_free_motion(name):
    robot, q0, _, q, qd = free_motion(name, False)
    q, qd = as_np(q), as_np(qd)
    if name == "twolink":
        kinetic, potential = twolink_energy(q, qd)
    else:
        ref = Reference(name, robot)
        kinetic, potential = np.array([[ref.energy(q[b, t], qd[b, t]) for t in range(q.shape[1])]
                                       for b in range(len(q))]).transpose(2, 0, 1)
    for b in range(len(q)):
        scale = kinetic[b].max()
        assert scale > 1.0, "the test motion should turn potential energy into motion"
        drift = np.ptp(kinetic[b] + potential[b])
        # to the integrator's accuracy (1e-6): observed 2e-8 .. 4e-7 of the kinetic energy
        assert drift <= 1e-6 * scale, f"{name} state {b}: energy drifts by {drift:.2e} J (max kinetic {scale:.3g} J)"


def test_smoothed_coulomb_law():
    robot = load("puma560", friction=True)
    plant = sim.Plant(robot)
    qd = torch.tensor([[2.0, -2.0, 0.0, 0.05, -0.05, 1e-4]], dtype=torch.float64)
    c = plant.coulomb(qd)[0]
    tp, tm = robot.coulomb[:, 0], robot.coulomb[:, 1]
    assert c[0] == tp[0] and c[1] == tm[1] and c[2] == 0          # T⁺ / T⁻ far from rest, 0 at rest
    assert 0 < c[5] < 0.01 * tp[5]                                   # smooth through 0
    viscous = robot.viscous * qd[0]
    np.testing.assert_allclose(as_np(c + viscous), friction_torque(robot, as_np(qd[0])), rtol=1e-14)
    exact = sim.Plant(robot, coulomb_velocity=0)                     # the robot's own sign law
    q = robot.poses["qn"][None]
    tau = torch.ones(1, 6, dtype=torch.float64)
    assert torch.equal(exact.acceleration(q, qd, tau), robot.forward_dynamics(q, qd, tau))


def lagrange_lock(M: np.ndarray, qd: np.ndarray, j: int) -> np.ndarray:
    """Velocity after an impulse λ·e_j that stops joint j: q̇⁺ = q̇⁻ − M⁻¹e_j·q̇⁻_j / (M⁻¹)_jj."""
    Minv = np.linalg.inv(M)
    return qd - Minv[:, j] * qd[j] / Minv[j, j]


def test_locked_joint_holds_still_and_the_others_follow_the_reduced_model():
    import pinocchio as pin
    robot = load("puma560", friction=False)
    ref = Reference("puma560", robot)
    q0 = torch.tensor([[0.2, 0.9, -1.8, 0.5, 0.7, 0.1]], dtype=torch.float64)
    qd0 = torch.tensor([[0.8, -0.6, 1.2, 1.5, -1.0, 2.0]], dtype=torch.float64)
    T, joint, start, stop = 40, 2, 5, 30
    tau = (robot.gravity(q0) + 1.0)[:, None].expand(1, T, 6).contiguous()
    fault = sim.LockedJoint(joint, start, stop)
    q, qd = sim.rollout(robot, q0, qd0, tau, DT, [fault], substeps=SUBSTEPS)
    assert torch.all(qd[0, start + 1:stop + 1, joint] == 0)
    assert torch.all(q[0, start:stop + 1, joint] == q[0, start, joint])
    assert qd[0, start, joint] != 0 and qd[0, stop + 2, joint] != 0      # moving before and after

    # the jump at the lock: an impulse along the locked coordinate only (pinocchio's M)
    qs, qds = as_np(q[0]), as_np(qd[0])
    M = ref.p.mass_matrix(qs[start][None])[0]
    after = lagrange_lock(M, qds[start], joint)
    assert abs(after[joint]) < 1e-15
    free = [j for j in range(6) if j != joint]
    np.testing.assert_allclose((M @ after)[free], (M @ qds[start])[free], rtol=1e-12)   # momentum kept

    # then the free joints follow pinocchio's reduced model with the joint fixed where it stopped
    model = pin.buildReducedModel(ref.p.model, [ref.p.joints[joint]], ref.p.config(qs[start]))
    data = model.createData()
    for i, j in enumerate(free):  # the reduced model keeps the others' armature
        model.armature[i] = float(robot.armature[j])
    from scipy.integrate import solve_ivp

    def rhs(t, x):
        return np.concatenate([x[5:], pin.aba(model, data, x[:5], x[5:], as_np(tau[0, 0])[free])])

    times = np.arange(stop - start + 1) * DT
    sol = solve_ivp(rhs, (0, times[-1]), np.concatenate([qs[start, free], after[free]]), method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=times)
    assert np.abs(qs[start:stop + 1][:, free] - sol.y[:5].T).max() <= TOL
    assert np.abs(qds[start + 1:stop + 1][:, free] - sol.y[5:].T[1:]).max() <= 10 * TOL


def test_lock_impulse_in_the_plant_matches_the_lagrange_multiplier_form():
    robot = load("puma560", friction=True)
    ref = Reference("puma560", robot)
    g = torch.Generator().manual_seed(7)
    q = robot.joint_limits.mean(1) + 0.5 * torch.randn(6, 6, generator=g, dtype=torch.float64)
    qd = torch.randn(6, 6, generator=g, dtype=torch.float64)
    locked = torch.eye(6, dtype=torch.bool)        # run b locks joint b
    after = sim.Plant(robot).lock(q, qd, locked)
    for b in range(6):
        M = ref.p.mass_matrix(as_np(q[b])[None])[0]
        expected = lagrange_lock(M, as_np(qd[b]), b)
        np.testing.assert_allclose(as_np(after[b]), expected, rtol=1e-10, atol=1e-12)
        assert after[b, b] == 0
    assert torch.equal(sim.Plant(robot).lock(q, qd, torch.zeros(6, 6, dtype=torch.bool)), qd)


def test_free_swinging_acceleration_is_forward_dynamics_with_its_torque_zeroed():
    robot = load("puma560", friction=True)
    ref = Reference("puma560", robot)
    plant = sim.Plant(robot)
    g = torch.Generator().manual_seed(3)
    q = robot.joint_limits.mean(1) + 0.5 * torch.randn(6, 6, generator=g, dtype=torch.float64)
    qd, tau = (5 * torch.randn(6, 6, generator=g, dtype=torch.float64) for _ in range(2))
    faults = [sim.FreeSwinging(b, start=0) for b in range(6)]
    schedule = Schedule.build(faults, 6, 6, 1, torch.float64, torch.device("cpu"))
    qdd = plant.acceleration(q, qd, schedule.applied(tau, schedule.active(0)))
    for b in range(6):
        zeroed = as_np(tau[b]).copy()
        zeroed[b] = 0.0                      # no actuator torque; armature and friction remain
        expected = ref.acceleration(as_np(q[b]), as_np(qd[b]), zeroed - friction_torque(robot, as_np(qd[b])))
        assert_rel(qdd[b][None], expected[None], what=f"free-swinging joint {b}")


def test_free_swinging_rollout_matches_tight_solve_ivp():
    robot = load("puma560", friction=True)
    ref = Reference("puma560", robot)
    q0 = torch.tensor([[0.2, 1.2, -1.5, 0.3, 0.5, 0.1]], dtype=torch.float64)
    qd0 = torch.tensor([[0.5, 0.4, -0.3, 0.2, 0.1, -0.2]], dtype=torch.float64)
    tau = robot.gravity(q0)[:, None].expand(1, SECOND, 6).contiguous()   # holds the arm until the fault
    q, qd = sim.rollout(robot, q0, qd0, tau, DT, [sim.FreeSwinging(1, start=0)], substeps=SUBSTEPS,
                        check_limits=False)
    zeroed = as_np(tau[0, 0]).copy()
    zeroed[1] = 0.0
    q_ref, _ = ref.integrate(as_np(q0[0]), as_np(qd0[0]), np.arange(SECOND + 1) * DT,
                             lambda q_, qd_: zeroed - friction_torque(robot, qd_))
    assert np.abs(as_np(q[0]) - q_ref).max() <= TOL
    assert q_ref[-1, 1] - q_ref[0, 1] < -0.3, "joint 1 should fall"


@pytest.mark.parametrize("fault, scale, offset", [
    (sim.FreeSwinging(1, start=3, stop=8), 0.0, 0.0),
    (sim.LossOfEffectiveness(1, start=3, stop=8, rho=0.25), 0.75, 0.0),
    (sim.TorqueBias(1, start=3, stop=8, bias=-1.5), 1.0, -1.5),
])
def test_actuator_faults_change_the_applied_torque_only(fault, scale, offset):
    robot = load("twolink", friction=True)
    q0 = torch.tensor([[0.4, 0.3]], dtype=torch.float64)
    tau = torch.linspace(5, 10, 12 * 2, dtype=torch.float64).reshape(1, 12, 2)
    changed = tau.clone()
    changed[0, 3:8, 1] = scale * tau[0, 3:8, 1] + offset
    faulty = sim.rollout(robot, q0, torch.zeros_like(q0), tau, DT, [fault])
    by_hand = sim.rollout(robot, q0, torch.zeros_like(q0), changed, DT)
    assert all(torch.equal(a, b) for a, b in zip(faulty, by_hand))
    healthy = sim.rollout(robot, q0, torch.zeros_like(q0), tau, DT)
    assert torch.equal(faulty[1][:, :4], healthy[1][:, :4]) and not torch.equal(faulty[1][:, 4], healthy[1][:, 4])


def random_puma_batch(seed: int) -> tuple:
    """The Puma with friction and 4 random runs of 12 intervals: (robot, q0, qd0, tau) near qn."""
    robot = load("puma560", friction=True)
    g = torch.Generator().manual_seed(seed)
    q0 = robot.poses["qn"] + 0.3 * torch.randn(4, 6, generator=g, dtype=torch.float64)
    qd0 = torch.randn(4, 6, generator=g, dtype=torch.float64)
    tau = robot.gravity(q0)[:, None] + torch.randn(4, 12, 6, generator=g, dtype=torch.float64)
    return robot, q0, qd0, tau


def test_batch_equals_one_by_one():
    robot, q0, qd0, tau = random_puma_batch(seed=11)
    B = len(q0)
    faults = [sim.LockedJoint(2, start=3), sim.FreeSwinging(0, start=1, stop=6), None,
              sim.TorqueBias(4, start=0, bias=0.5)]
    q, qd = sim.rollout(robot, q0, qd0, tau, DT, faults)
    for b in range(B):
        q1, qd1 = sim.rollout(robot, q0[b:b + 1], qd0[b:b + 1], tau[b:b + 1], DT, faults[b:b + 1])
        torch.testing.assert_close(q[b:b + 1], q1, rtol=0, atol=ROUNDING)
        torch.testing.assert_close(qd[b:b + 1], qd1, rtol=0, atol=ROUNDING)


def test_compiled_integration_matches_the_torch_stages():
    """Plant.advance runs the robot's compiled RK4 (float64, no gradient); the torch stages of
    Plant.step must give the same runs, locked and free-swinging joints included."""
    robot, q0, qd0, tau = random_puma_batch(seed=12)
    B = len(q0)
    faults = [sim.LockedJoint(2, start=3), sim.FreeSwinging(0, start=1, stop=6), None, sim.LockedJoint(5, start=0)]
    runs = [sim.rollout(r, q0, qd0, tau, DT, faults) for r in (robot, robot.with_compiled(False))]
    for compiled, torch_path in zip(*runs):
        assert_rel(compiled.reshape(B, -1), torch_path.reshape(B, -1), rtol=REORDERED_RTOL)


def test_compiled_integration_of_a_mismatched_plant_matches_the_torch_stages():
    """Each run's payload and friction scales reach the compiled RK4 (its per-run constants)."""
    robot, q0, qd0, tau = random_puma_batch(seed=13)
    B = len(q0)
    g = torch.Generator().manual_seed(3)
    mismatch = sim.Mismatch(payload=1 + torch.rand(B, generator=g, dtype=torch.float64),
                            friction=0.5 + torch.rand(B, 6, generator=g, dtype=torch.float64))
    ends = []
    for r in (robot, robot.with_compiled(False)):
        plant = sim.Plant(r, mismatch=mismatch)
        q, qd = q0, qd0
        for t in range(tau.shape[1]):
            q, qd = plant.advance(q, qd, tau[:, t], DT / SUBSTEPS, SUBSTEPS, None)
        ends.append(torch.cat([q, qd], 1))
    assert_rel(ends[0], ends[1], rtol=REORDERED_RTOL)
    nominal = sim.rollout(robot, q0, qd0, tau, DT, substeps=SUBSTEPS)
    assert (ends[0] - torch.cat([nominal[0][:, -1], nominal[1][:, -1]], 1)).abs().max() > 1e-3


def test_default_substeps_bound_the_internal_step():
    from fdi.sim.plant import default_substeps
    assert [default_substeps(dt) for dt in (0.001, 0.0025, 0.005, 0.01, 0.011)] == [1, 1, 2, 4, 5]
    assert math.isclose(sim.MAX_STEP, 2.5e-3)
