"""The plant's stick-slip friction (`StickSlip`, Karnopp's law in the compiled RK4) on known cases
and against an independent event-located solution (scipy's solve_ivp at 1e-12, whose events place
every stop and breakaway exactly)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fdi import sim
from tests.sim.support import load

scipy_integrate = pytest.importorskip("scipy.integrate")

DT, SUBSTEPS = 0.01, 4
LAW = sim.StickSlip(static=1.3, stribeck_velocity=0.02)


def waist_only():
    """The Puma with friction, every joint but the waist held: a 1-dof joint J q̈ = τ − F(q̇) (the
    waist's axis is vertical, so no gravity, and M does not depend on its angle)."""
    robot = load("puma560", friction=True)
    q = robot.poses["qn"][None]
    locked = torch.tensor([[False, True, True, True, True, True]])
    J = float(robot.mass_matrix(q)[0, 0, 0])
    return robot, q, locked, J


def run(plant, q, locked, tau):
    """(q, q̇) of joint 0 at samples 0..T for the waist torques tau (T,) held over each interval."""
    qd = torch.zeros_like(q)
    out = [(float(q[0, 0]), 0.0)]
    for value in tau:
        torque = torch.zeros_like(q)
        torque[0, 0] = value
        q, qd = plant.advance(q, qd, torque, DT / SUBSTEPS, SUBSTEPS, locked)
        out.append((float(q[0, 0]), float(qd[0, 0])))
    return np.array(out)


class WaistReference:
    """The same 1-dof joint with Karnopp's law, integrated interval by interval by solve_ivp with the
    stops (q̇ = 0) located as events; at rest the joint sticks while |τ| is within its breakaway level."""

    def __init__(self, robot, J: float, law: sim.StickSlip):
        self.J, self.viscous = J, float(robot.viscous[0])
        self.coulomb = [float(robot.coulomb[0, 0]), float(robot.coulomb[0, 1])]
        self.static = [law.static * c for c in self.coulomb]
        self.vs = law.stribeck_velocity

    def friction(self, v: float, side: int) -> float:
        k = 0 if side > 0 else 1
        c, s = self.coulomb[k], self.static[k]
        return self.viscous * v + c + (s - c) * np.exp(-(v / self.vs) ** 2)

    def run(self, tau: np.ndarray) -> np.ndarray:
        q, v, out = 0.0, 0.0, [(0.0, 0.0)]
        for value in tau:
            t, end = 0.0, DT
            while t < end:
                if v == 0.0:
                    side = 1 if value > self.static[0] else (-1 if value < self.static[1] else 0)
                    if side == 0:
                        break                      # stuck for the rest of the interval
                else:
                    side = 1 if v > 0 else -1
                stop = lambda _, x: x[1]           # noqa: E731
                stop.terminal, stop.direction = True, -side
                sol = scipy_integrate.solve_ivp(
                    lambda _, x: [x[1], (value - self.friction(x[1], side)) / self.J], (t, end), [q, v],
                    method="DOP853", rtol=1e-12, atol=1e-12, events=stop)
                q, v = sol.y[0, -1], sol.y[1, -1]
                if sol.status == 1:                # stopped: at rest from here
                    t, v = sol.t_events[0][0], 0.0
                    q = sol.y_events[0][0][0]
                else:
                    t = end
            out.append((q, v))
        return np.array(out)


def test_a_joint_below_its_breakaway_level_does_not_move():
    """The whole arm at rest, gravity held and each joint pushed at 90 % of its breakaway level:
    nothing moves, bit for bit, over 1 s; the tanh law lets the same arm creep."""
    robot = load("puma560", friction=True)
    q0 = robot.poses["qn"][None]
    push = 0.9 * LAW.static * robot.coulomb[:, 0]
    tau = robot.gravity(q0) + push
    stuck = sim.Plant(robot, coulomb_velocity=0, stick_slip=LAW)
    smooth = sim.Plant(robot)
    for plant, moves in ((stuck, False), (smooth, True)):
        q, qd = q0, torch.zeros_like(q0)
        for _ in range(100):
            q, qd = plant.advance(q, qd, tau, DT / SUBSTEPS, SUBSTEPS, None)
        if moves:
            assert (q - q0).abs().max() > 1e-3
        else:
            assert torch.equal(q, q0) and torch.equal(qd, torch.zeros_like(qd))


def test_a_joint_breaks_away_at_its_static_level():
    """Under a torque ramp the waist first moves over the interval whose torque exceeds its breakaway
    level, static × Coulomb, and not one before."""
    robot, q, locked, _ = waist_only()
    level = LAW.static * float(robot.coulomb[0, 0])
    tau = np.linspace(0, 1.5 * level, 150)
    motion = run(sim.Plant(robot, coulomb_velocity=0, stick_slip=LAW), q, locked, tau)
    first = int(np.flatnonzero(tau > level)[0])
    assert np.all(motion[:first + 1, 1] == 0) and np.all(motion[:first + 1, 0] == motion[0, 0])
    assert motion[first + 1, 1] > 0


def test_the_stribeck_dip_holds_a_joint_at_rest_that_keeps_sliding_once_moving():
    """Between the Coulomb and the breakaway level the torque cannot start the joint, yet it keeps a
    sliding joint going (friction falls with speed from static to Coulomb: the Stribeck dip)."""
    robot, q, locked, _ = waist_only()
    plant = sim.Plant(robot, coulomb_velocity=0, stick_slip=LAW)
    coulomb = float(robot.coulomb[0, 0])
    between = coulomb + 0.5 * (LAW.static - 1) * coulomb       # halfway between Coulomb and breakaway
    held = run(plant, q, locked, np.full(50, between))
    assert np.all(held[:, 1] == 0)
    kick = np.concatenate([np.full(20, 1.5 * LAW.static * coulomb), np.full(50, between)])
    sliding = run(plant, q, locked, kick)
    assert np.all(sliding[21:, 1] > 0.05)
    v = torch.linspace(1e-4, 0.2, 400, dtype=torch.float64)
    curve = plant.friction(torch.zeros(len(v), 6, dtype=torch.float64).index_put_(
        (torch.arange(len(v)), torch.zeros(len(v), dtype=torch.long)), v))[:, 0]
    dip = int(curve.argmin())
    assert 0 < dip < len(v) - 1 and curve[0] > curve[dip] < curve[-1]    # falls from static, then rises


@pytest.mark.parametrize("substeps, tol", [(SUBSTEPS, 5e-5), (40, 5e-7)])
def test_stick_slip_matches_the_event_located_solution(substeps, tol):
    """A sinusoidal torque above the breakaway level: the joint sticks, breaks away, stops and
    reverses, through 3 s; positions within tol (rad) of the exact solution (measured: 1.3e-5 and
    1.4e-7, second order in the step), velocities exactly 0 wherever the reference is at rest, and
    no more reversals than it has (no chatter)."""
    robot, q, locked, J = waist_only()
    reference = WaistReference(robot, J, LAW)
    t = np.arange(300) * DT
    tau = 1.6 * reference.static[0] * np.sin(2 * np.pi * 0.5 * t)
    plant = sim.Plant(robot, coulomb_velocity=0, stick_slip=LAW)
    qd = torch.zeros_like(q)
    got = [(0.0, 0.0)]
    q_run = q.clone()
    for value in tau:
        torque = torch.zeros_like(q)
        torque[0, 0] = value
        q_run, qd = plant.advance(q_run, qd, torque, DT / substeps, substeps, locked)
        got.append((float(q_run[0, 0] - q[0, 0]), float(qd[0, 0])))
    got, want = np.array(got), reference.run(tau)
    assert np.abs(got[:, 0] - want[:, 0]).max() < tol
    at_rest = want[:, 1] == 0
    assert at_rest.sum() > 20 and np.all(got[at_rest, 1] == 0)
    assert np.abs(got[:, 1] - want[:, 1]).max() < 100 * tol
    assert np.count_nonzero(np.diff(np.sign(got[:, 1][got[:, 1] != 0]))) <= np.count_nonzero(
        np.diff(np.sign(want[:, 1][want[:, 1] != 0])))


def test_the_sliding_acceleration_includes_the_stribeck_excess():
    """Plant.acceleration of a sliding state with stiction: the same q̈ with and without a unit
    friction mismatch (the mismatched path adds `Plant.friction` to its bias), and not the sign law's."""
    robot = load("puma560", friction=True)
    q = robot.poses["qn"][None]
    qd = torch.tensor([[0.004, -0.01, 0.02, 0.5, -0.003, 0.0]], dtype=torch.float64)
    tau = robot.gravity(q)
    plain = sim.Plant(robot, coulomb_velocity=0, stick_slip=LAW).acceleration(q, qd, tau)
    unit = sim.Mismatch(friction=torch.ones(1, 6, dtype=torch.float64))
    mismatched = sim.Plant(robot, coulomb_velocity=0, mismatch=unit, stick_slip=LAW).acceleration(q, qd, tau)
    torch.testing.assert_close(plain, mismatched, rtol=1e-12, atol=1e-12)
    sign_law = sim.Plant(robot, coulomb_velocity=0).acceleration(q, qd, tau)
    assert (plain - sign_law).abs().max() > 1e-3
