"""An independent closed-loop plant: a bundled arm in MuJoCo, for judging fdi's detectors on data
fdi did not make (scripts/studies/independent_check.py).

What is MuJoCo's and not fdi's: the rigid-body dynamics (MuJoCo's compiler reads the URDF itself),
the integrator (its own, at its own timestep), the dry friction (each joint's `frictionloss`:
MuJoCo's constraint-based Coulomb friction with stiction, symmetric, one level per joint), the
joint stops (its soft joint limits) and the locked joint (an equality constraint that holds the
joint at its position from the onset). What is fdi's: the parameters (URDF, armature and viscous
friction of `fdi.robots.load`), the controller the caller passes (e.g. `fdi.sim.ComputedTorque` on
a nominal model), the reference motion and the fault catalogue's meaning (`fdi.sim.faults`).

- `mujoco_arm(robot, frictionloss)`: the MjModel of a URDF robot, its inertias exactly the URDF's;
- `closed_loop(...)`: runs sampled every dt, the controller called on every sample, the torque held
  over the interval, sensor noise on the recorded (and, with feedback="measured", the fed back)
  state; optionally Coulomb friction as the plain sign law instead, applied at every MuJoCo step;
- `write_recording(path, ...)`: the runs as an `.npz` recording (`fdi.datasets.read_recording`).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import torch

from fdi.robots import Robot
from fdi.sim.faults import Fault

FEEDBACK = ("measured", "true")
# Impedance of the dry friction and the lock: MuJoCo's constraints are soft, and with its defaults
# (time constant 20 ms, impedance 0.9-0.95) a Puma joint under half its frictionloss creeps at
# ~4 mrad/s. With the time constant at 2 timesteps (the stiffest MuJoCo advises) and impedance
# 0.999 it creeps at ~7 µrad/s, a thousandth of the sensor noise.
STIFF = 0.999


def mujoco_arm(robot: Robot, frictionloss: Sequence[float], *, timestep: float = 1e-3,
               integrator: str = "rk4") -> mujoco.MjModel:
    """`robot`'s URDF compiled by MuJoCo, with the robot's armature, viscous friction (damping) and
    gravity, dry friction `frictionloss` (N·m per joint), one inactive joint-equality constraint
    per joint (`closed_loop` activates it to lock the joint) and MuJoCo's soft joint limits. The
    friction and the lock are made stiff (`STIFF`); the joint limits keep MuJoCo's defaults.
    integrator: MuJoCo's (mjINT_<name>). Its RK4 at 1 ms follows fdi's simulator on the
    frictionless Puma to 3e-7 rad/s over 0.5 s; its first-order implicitfast at 1 ms is 3e-3 rad/s
    off, a third of the sensor noise, so RK4 is the default.

    MuJoCo's compiler refuses inertias that no body can have (it needs positive principal moments
    satisfying A + B >= C); Corke's Puma 560 has such (link 1: mass 0 and an inertia about its joint
    axis only; link 3: 0.066 + 0.0125 < 0.086). So the model is compiled with the compiler's repairs
    (balanceinertia, boundmass, boundinertia) and then every body's mass and inertia are written back
    exactly as the URDF gives them (MuJoCo's dynamics take any values), and the constants that
    depend on them are recomputed (`mj_setConst`). tests/testing/test_independent.py checks M(q) and
    the bias torque against fdi and pinocchio.
    """
    spec = mujoco.MjSpec.from_file(robot.source)
    spec.compiler.fusestatic = False         # keep every link a body of its own
    spec.compiler.balanceinertia = True
    spec.compiler.boundmass = spec.compiler.boundinertia = 1e-6
    spec.option.timestep = timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    spec.option.gravity = robot.gravity_acceleration.tolist()
    inertials = {body.name: _principal(body) for body in spec.bodies if body.name != "world"}
    for name in robot.joint_names:
        lock = spec.add_equality()
        lock.type, lock.name1, lock.active = mujoco.mjtEq.mjEQ_JOINT, name, False
        lock.data[:5] = 0.0                  # q − qpos0 = data[0], set at the onset
    model = spec.compile()
    for name, (mass, quat, moments) in inertials.items():
        body = model.body(name).id
        model.body_mass[body], model.body_iquat[body], model.body_inertia[body] = mass, quat, moments
    names = tuple(model.joint(j).name for j in range(model.njnt))
    if names != tuple(robot.joint_names):
        raise ValueError(f"{robot.name}: MuJoCo's joints {names} are not fdi's {robot.joint_names}")
    model.dof_armature[:] = robot.armature.numpy()
    model.dof_damping[:] = robot.viscous.numpy()
    model.dof_frictionloss[:] = np.asarray(frictionloss, dtype=np.float64)
    for solref, solimp in ((model.dof_solref, model.dof_solimp), (model.eq_solref, model.eq_solimp)):
        solref[:], solimp[:, :2] = (2 * timestep, 1.0), STIFF
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def _principal(body) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, inertial-frame quaternion, principal moments) of a spec body's URDF inertial, before
    the compiler touches it: the full inertia diagonalised in the URDF's inertial frame."""
    xx, yy, zz, xy, xz, yz = (0.0 if np.isnan(v) else v for v in body.fullinertia)
    moments, axes = np.linalg.eigh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    axes[:, 2] *= np.linalg.det(axes)        # a rotation
    frame, principal = np.zeros(9), np.zeros(4)
    mujoco.mju_quat2Mat(frame, np.asarray(body.iquat, dtype=np.float64))
    mujoco.mju_mat2Quat(principal, (frame.reshape(3, 3) @ axes).ravel())
    return float(body.mass), principal, moments


@dataclass(frozen=True)
class ClosedLoop:
    """B runs of T sample intervals: measured q, qd and the true state `(B, T+1, n)`; tau `(B, T, n)`
    the commanded torque held over each interval; active `(B, T)` where a run's fault acts."""
    q: np.ndarray
    qd: np.ndarray
    q_true: np.ndarray
    qd_true: np.ndarray
    tau: np.ndarray
    active: np.ndarray


Reference = Callable[[float], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]
Controller = Callable[..., tuple[torch.Tensor, torch.Tensor]]


def closed_loop(model: mujoco.MjModel, controller: Controller, reference: Reference, samples: int, dt: float,
                faults: Sequence[Fault | None], noise_seeds: Sequence[int], *, noise: tuple[float, float],
                feedback: str = "measured", coulomb: np.ndarray | None = None) -> ClosedLoop:
    """Simulate B = len(faults) runs in MuJoCo from rest at the reference's start.

    controller: `(q, qd, q_ref, qd_ref, qdd_ref) -> (tau, saturated)` on `(B, n)` float64 tensors
    (`fdi.sim.ComputedTorque`), called once per sample on the measured (feedback="measured") or
    true state. reference: `t -> (q_ref, qd_ref, qdd_ref)` `(B, n)` (`fdi.sim.Segments`). faults: one
    per run, acting over intervals start <= t < stop (`fdi.sim.faults`: a locked joint is held by
    its equality constraint at its position at the onset; otherwise the applied torque of the
    joint is gain·τ + bias, the motor's armature and friction staying). noise_seeds: run b's sensor
    noise comes from numpy's generator seeded with noise_seeds[b] (a fault-free twin with the same
    seed sees the same noise). noise: (σ_q rad, σ_qd rad/s). coulomb: `(n, 2)` friction torques
    when q̇ > 0 and when q̇ < 0 (`Robot.coulomb`) applied as the plain sign law, explicitly at every
    MuJoCo step (0 at q̇ = 0 exactly), as a simple simulator does, instead of or besides the model's
    frictionloss; None: none.
    """
    if feedback not in FEEDBACK:
        raise ValueError(f"feedback: expected one of {FEEDBACK}, got {feedback!r}")
    substeps = round(dt / model.opt.timestep)
    if substeps < 1 or abs(substeps * model.opt.timestep - dt) > 1e-9 * dt:
        raise ValueError(f"dt {dt} s is not a whole number of MuJoCo timesteps ({model.opt.timestep} s)")
    B, n, T = len(faults), model.nv, samples
    models = [copy.deepcopy(model) for _ in range(B)]   # the lock's position is a model constant
    datas = [mujoco.MjData(m) for m in models]
    start = reference(0.0)[0].numpy()
    for d, q0 in zip(datas, start):
        d.qpos[:] = q0
    e = np.stack([np.random.default_rng(s).standard_normal((T + 1, 2, n)) for s in noise_seeds])
    e *= np.array(noise)[:, None]
    out = {k: np.zeros((B, T + 1, n)) for k in ("q_true", "qd_true")}
    tau_out, active = np.zeros((B, T, n)), np.zeros((B, T), dtype=bool)
    for t in range(T + 1):
        out["q_true"][:, t] = [d.qpos for d in datas]
        out["qd_true"][:, t] = [d.qvel for d in datas]
        if t == T:
            break
        true = torch.from_numpy(out["q_true"][:, t]), torch.from_numpy(out["qd_true"][:, t])
        state = true if feedback == "true" else tuple(x + torch.from_numpy(e[:, t, i]) for i, x in enumerate(true))
        tau = controller(*state, *reference(t * dt))[0].numpy()
        tau_out[:, t] = tau
        for b, (m, d, fault) in enumerate(zip(models, datas, faults)):
            applied = tau[b].copy()
            if fault is not None and fault.start <= t < (T if fault.stop is None else fault.stop):
                active[b, t] = True
                locked, gain, bias = fault.effect()
                if locked and not d.eq_active[fault.joint]:
                    m.eq_data[fault.joint, 0] = d.qpos[fault.joint] - m.qpos0[fault.joint]
                    d.eq_active[fault.joint] = 1
                applied[fault.joint] = gain * applied[fault.joint] + bias
            elif fault is not None:
                d.eq_active[fault.joint] = 0
            _advance(m, d, applied, substeps, coulomb)
    return ClosedLoop(q=out["q_true"] + e[:, :, 0], qd=out["qd_true"] + e[:, :, 1], **out, tau=tau_out,
                      active=active)


def _advance(model: mujoco.MjModel, data: mujoco.MjData, applied: np.ndarray, substeps: int,
             coulomb: np.ndarray | None) -> None:
    """One sample interval of MuJoCo steps under the applied joint torques (minus the sign law's)."""
    if coulomb is None:
        data.qfrc_applied[:] = applied
        mujoco.mj_step(model, data, nstep=substeps)
        return
    for _ in range(substeps):
        friction = np.where(data.qvel > 0, coulomb[:, 0], np.where(data.qvel < 0, coulomb[:, 1], 0.0))
        data.qfrc_applied[:] = applied - friction
        mujoco.mj_step(model, data)


def write_recording(path: str | os.PathLike, runs: ClosedLoop, labels: np.ndarray, joint_names: Sequence[str],
                    dt: float) -> Path:
    """The measured runs as an `.npz` recording: q, qd `(B, T+1, n)`, tau `(B, T, n)`, labels `(B, T)`
    (0 none, k the detector's fault k), joint_names, dt (layout: `fdi.datasets.recording`)."""
    path = Path(path)
    np.savez(path, q=runs.q, qd=runs.qd, tau=runs.tau, labels=labels.astype(np.int64),
             joint_names=np.array(joint_names), dt=np.float64(dt))
    return path
