"""Closed-loop Puma 560 simulation throughput: fdi.sim batched vs pinocchio one run at a time.

Both sides do the same work, with conf/robot/puma560.yaml's settings: Δt = 10 ms, 4 RK4 substeps,
Coulomb friction smoothed by tanh(q̇/0.05), computed torque with PD on the exact model (friction
fed forward at the reference velocity) and torque limits, random point-to-point motions, every fourth run with a
free-swinging joint for 10 samples from a fifth of the run on. The pinocchio side runs one trajectory at a time in a Python
loop: pin.rnea for the controller, pin.aba for each RK4 stage, numpy for the rest. Throughput is
simulated samples per second (runs × sample intervals / wall time of the whole call), measured in
one process, side by side, best of 3 interleaved repeats, with the load average printed. The
batched side runs its default path (float64: the robot's compiled kernels integrate each interval,
one thread) and, with --torch-path, the torch ops too, with each torch thread count of --threads
(default 1); the pinocchio loop is single-threaded by nature. The pinocchio trajectories are
checked against fdi's.

    python scripts/benchmarks/sim.py [--samples 50] [--batches 1 64 1024] [--threads 1 2]
        [--pinocchio-runs 64] [--torch-path]
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import torch
import yaml

from fdi import robots, sim

CONFIG = Path(__file__).parents[2] / "conf" / "robot" / "puma560.yaml"


def workload(robot: robots.Robot, cfg: dict, runs: int, samples: int, seed: int = 0):
    """Random motions and faults for `runs` runs (the same first runs for every batch size)."""
    ref = cfg["reference"]
    start, goal = sim.random_motions(robot, runs, torch.Generator().manual_seed(seed), ref["margin"],
                                     ref["max_displacement"])
    onset = samples // 5   # a short fault: a falling joint must not reach its limit
    faults = [sim.FreeSwinging((b // 4) % 3, onset, onset + 10) if b % 4 == 3 else None for b in range(runs)]
    return start, goal, faults


def run_fdi(robot, cfg, controller, start, goal, faults, samples):
    reference = sim.Quintic(start, goal, cfg["reference"]["duration"])
    names = [f"free_swinging_joint{j}" for j in range(3)]
    return sim.simulate(robot, reference, samples, cfg["dt"], controller=controller, faults=faults,
                        fault_names=names, substeps=cfg["substeps"], coulomb_velocity=cfg["coulomb_velocity"])


class PinocchioLoop:
    """The same closed loop, one trajectory at a time, on pinocchio."""

    def __init__(self, robot: robots.Robot, cfg: dict):
        self.model = pin.buildModelFromXML(Path(robot.source).read_text())  # the robot the config names
        self.data = self.model.createData()
        assert list(self.model.names)[1:] == list(robot.joint_names)
        self.model.armature[:] = robot.armature.numpy()
        self.viscous = robot.viscous.numpy()
        c = robot.coulomb.numpy()
        self.tc_pos, self.tc_neg = c[:, 0], c[:, 1]
        self.mean, self.skew = 0.5 * (c[:, 0] - c[:, 1]), 0.5 * (c[:, 0] + c[:, 1])
        self.v = cfg["coulomb_velocity"]
        self.kp, self.kd = cfg["controller"]["kp"], cfg["controller"]["kd"]
        self.limits = np.array(cfg["controller"]["torque_limits"])
        self.lo, self.hi = robot.joint_limits.numpy().T
        self.dt, self.substeps, self.duration = cfg["dt"], cfg["substeps"], cfg["reference"]["duration"]

    def plant_acceleration(self, q, qd, tau):
        s = np.tanh(qd / self.v)
        return pin.aba(self.model, self.data, q, qd, tau - self.viscous * qd - s * (self.mean + self.skew * s))

    def run(self, start, goal, fault, samples):
        q, qd = start.copy(), np.zeros_like(start)
        delta, D = goal - start, self.duration
        h = self.dt / self.substeps
        qs, qds, taus = [q], [qd], []
        for t in range(samples):
            s = min(max(t * self.dt / D, 0.0), 1.0)
            q_ref = start + delta * s ** 3 * (10 + s * (-15 + 6 * s))
            qd_ref = delta * 30 * s * s * (1 - s) ** 2 / D
            qdd_ref = delta * 60 * s * (1 - s) * (1 - 2 * s) / D ** 2
            command = qdd_ref + self.kd * (qd_ref - qd) + self.kp * (q_ref - q)
            coulomb = np.where(qd_ref > 0, self.tc_pos, np.where(qd_ref < 0, self.tc_neg, 0.0))
            tau = pin.rnea(self.model, self.data, q, qd, command) + self.viscous * qd_ref + coulomb
            tau = np.clip(tau, -self.limits, self.limits)
            applied = tau.copy()
            if fault is not None and fault.start <= t < fault.stop:
                applied[fault.joint] = 0.0
            for _ in range(self.substeps):
                a1 = self.plant_acceleration(q, qd, applied)
                v2 = qd + 0.5 * h * a1
                a2 = self.plant_acceleration(q + 0.5 * h * qd, v2, applied)
                v3 = qd + 0.5 * h * a2
                a3 = self.plant_acceleration(q + 0.5 * h * v2, v3, applied)
                v4 = qd + h * a3
                a4 = self.plant_acceleration(q + h * v3, v4, applied)
                q = q + (h / 6) * (qd + 2 * v2 + 2 * v3 + v4)
                qd = qd + (h / 6) * (a1 + 2 * a2 + 2 * a3 + a4)
            if not (np.isfinite(q).all() and np.isfinite(qd).all() and (q >= self.lo).all() and (q <= self.hi).all()):
                raise RuntimeError(f"pinocchio loop: state out of range at sample {t + 1}")
            qs.append(q), qds.append(qd), taus.append(tau)
        return np.array(qs), np.array(qds), np.array(taus)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=50, help="sample intervals per run (10 ms each)")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    parser.add_argument("--pinocchio-runs", type=int, default=64)
    parser.add_argument("--threads", type=int, nargs="+", default=[1], help="torch threads for fdi.sim")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many interleaved measurements")
    parser.add_argument("--torch-path", action="store_true", help="also time fdi.sim on the torch ops")
    args = parser.parse_args()
    torch.set_num_threads(1)
    # the controller saturates on some free-swinging joints; that is part of the work, not news
    warnings.filterwarnings("ignore", message="simulate: .* saturated")

    cfg = yaml.safe_load(CONFIG.read_text())
    robot = robots.load(cfg["name"])
    c = cfg["controller"]
    paths = {"": robot, ", torch ops": robot.with_compiled(False)} if args.torch_path else {"": robot}
    controllers = {path: sim.ComputedTorque(r, c["kp"], c["kd"], c["torque_limits"]) for path, r in paths.items()}
    start, goal, faults = workload(robot, cfg, max(args.batches + [args.pinocchio_runs]), args.samples)
    for path, r in paths.items():  # warm-up (imports, caches)
        run_fdi(r, cfg, controllers[path], start[:2], goal[:2], faults[:2], 2)

    loop = PinocchioLoop(robot, cfg)
    P = args.pinocchio_runs
    best: dict[str, float] = {}
    reference = results = None
    def timed(name, work):
        t0 = time.perf_counter()
        out = work()
        best[name] = min(best.get(name, math.inf), time.perf_counter() - t0)
        return out

    for _ in range(args.repeats):      # interleaved, best of `repeats`: the cores are shared
        for (path, r), threads, B in itertools.product(paths.items(), args.threads, args.batches):
            torch.set_num_threads(threads)
            runs = timed((path, threads, B), lambda: run_fdi(r, cfg, controllers[path], start[:B], goal[:B],
                                                             faults[:B], args.samples))
            if reference is None or B > reference.batch:
                reference = runs
        torch.set_num_threads(1)
        results = timed(("pinocchio", P), lambda: [loop.run(start[b].numpy(), goal[b].numpy(), faults[b], args.samples)
                                         for b in range(P)])
    pinocchio = best.pop(("pinocchio", P))
    pin_rate = P * args.samples / pinocchio
    rows = [(f"fdi.sim{path}, {B} trajectories in one call", threads, B * args.samples / wall, wall)
            for (path, threads, B), wall in best.items()]
    rows.append((f"pinocchio, {P} trajectories one at a time", 1, pin_rate, pinocchio))

    k = min(P, reference.batch)
    dq = max(np.abs(results[b][0] - reference.q_true[b].numpy()).max() for b in range(k))
    dtau = max(np.abs(results[b][2] - reference.tau[b].numpy()).max() for b in range(k))

    print(f"Puma 560 closed loop: dt = {cfg['dt']} s, {cfg['substeps']} RK4 substeps, {args.samples} samples per run, "
          f"best of {args.repeats}; torch {torch.__version__}, pinocchio {pin.__version__}; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"| {'simulation':<54} | threads | {'samples/s':>10} | {'wall s':>7} | {'vs pinocchio':>12} |")
    print(f"|{'-' * 56}|--------:|{'-' * 12}|{'-' * 9}|{'-' * 14}|")
    for name, threads, rate, wall in rows:
        print(f"| {name:<54} | {threads:>7} | {rate:>10.0f} | {wall:>7.2f} | {rate / pin_rate:>11.2f}× |")
    print(f"same trajectories: max |q_fdi − q_pinocchio| = {dq:.1e} rad, max |τ_fdi − τ_pinocchio| = {dtau:.1e} N·m "
          f"over {k} runs; {int(reference.saturated.sum())} saturated torques in the {reference.batch} runs")
    if not (math.isfinite(dq) and dq < 1e-6):
        raise SystemExit("the pinocchio loop does not reproduce fdi's trajectories: the comparison is void")


if __name__ == "__main__":
    main()
