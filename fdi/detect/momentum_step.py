"""`MomentumStepProgram`: the momentum observer's detector one sample at a time, in one compiled call.

The call (`fdi.detect.momentum_kernel.step`, numba) does what `MomentumStream.step` and
`ResidualStepProgram.step` do in Python: p = M(q)q̇ and Cᵀq̇ − g − τ_f of the sample's state
(`fdi.robots.kernels.state_momentum_terms`), the observer's update, the friction band at the
pattern's speed, the folded RBFN scores (`fdi.detect.folded.FoldedRBFN`), the novelty and the rule of
`step_decision` (N consecutive outputs, the residual gate, the unknown-fault rule), non-finite
samples treated alike. Why one call: numba checks the type of each array argument on every call
(a few tenths of a µs each), so the constants, the state and the sample are packed into one
float64 and one int64 array, each section at the offset the int array's header holds
(`fdi.detect.momentum_layout`), and the kernel takes views of them.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from fdi.detect.momentum_layout import (BAND, CAUCHY, CENTERS, DEADZONE, DOF, F_A, F_A_EXT, F_CENTERS, F_DECAY,
                                        F_JOINTS, F_MOTION, F_NOVELTY, F_NOVELTY_MAP, F_OBSERVER, F_REST, F_SAMPLE,
                                        F_SCORES, F_SETTINGS, F_TERMS, F_V, F_WEIGHTS, F_WORLD, F_Z, HEADER,
                                        I_MONITORED, I_RUNS, I_STATE, I_TREE, K, N, N_CONSECUTIVE, NEEDS_NOVELTY,
                                        NO_BAND, SCALE, STATE, UNKNOWN, UNKNOWN_CONSECUTIVE)
from fdi.detect.folded import FoldedRBFN, rule_state
from fdi.detect.rule import NOT_ASSESSED
from fdi.detect.spec import DetectorSpec
from fdi.residuals.base import FeatureMap
from fdi.residuals.mlp_residual import with_bias
from fdi.residuals.momentum import MomentumResidual


class Packed:
    """Arrays laid end to end in one float64 and one int64 array, each section's offset recorded in
    the int array's header."""

    def __init__(self) -> None:
        self.floats: list[np.ndarray] = []
        self.ints: list[np.ndarray] = [np.zeros(HEADER, dtype=np.int64)]
        self.sizes = [0, HEADER]

    def add(self, slot: int, x: object, dtype: type = np.float64) -> None:
        """Section `slot` holding x (flattened, C order)."""
        kind = 0 if dtype is np.float64 else 1
        x = np.ascontiguousarray(x, dtype=dtype).reshape(-1)
        self.ints[0][slot] = self.sizes[kind]
        (self.floats, self.ints)[kind].append(x)
        self.sizes[kind] += x.size

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.floats), np.concatenate(self.ints)


class MomentumStepProgram:
    """The monitor's state and one-sample step for the momentum observer (module docstring); the
    attributes `Monitor` reads of `ResidualStepProgram`, with `state` and `run_lengths` as numpy
    views of the packed int array."""

    NOT_ASSESSED = NOT_ASSESSED

    def __init__(self, observer: MomentumResidual, fm: FeatureMap, head: FoldedRBFN, spec: DetectorSpec) -> None:
        from fdi.detect.momentum_kernel import step  # numba: imported by the first momentum Monitor
        self._step = step
        self.dof, self.joints, self.robot = spec.dof, list(spec.joints), spec.robot
        model = observer.model.single(observer.coulomb_velocity).model
        n, outputs, m, dof = len(self.joints), head.offset.shape[0], head.centers.shape[0], spec.dof
        unknown_threshold, residual_gate, needs_novelty, runs = rule_state(spec, outputs)
        band = observer.friction_band
        packed = Packed()
        header = packed.ints[0]
        header[[DOF, N, K, CENTERS, N_CONSECUTIVE, UNKNOWN_CONSECUTIVE]] = (dof, n, outputs, m, spec.n_consecutive,
                                                                          spec.unknown_consecutive)
        mode = NO_BAND if band is None else {"deadzone": DEADZONE, "scale": SCALE}[band.mode]
        unknown = math.isfinite(unknown_threshold)
        header[[CAUCHY, BAND, UNKNOWN, NEEDS_NOVELTY]] = head.cauchy, mode, unknown, needs_novelty
        packed.add(F_WORLD, model.world)
        packed.add(F_JOINTS, model.joints)
        packed.add(F_DECAY, observer.decay)
        packed.add(F_SETTINGS, [observer.dt, spec.threshold, unknown_threshold, residual_gate,
                                1.0 if band is None else band.velocity])
        packed.add(F_REST, np.zeros(n) if band is None else band.rest)
        packed.add(F_MOTION, np.zeros(n) if band is None else band.motion)
        packed.add(F_A, with_bias(head.A, head.a0))
        packed.add(F_CENTERS, head.centers)
        packed.add(F_WEIGHTS, with_bias(head.weights_t, head.offset))
        packed.add(F_NOVELTY_MAP, with_bias(fm.M[:n], fm.m0[:n]))
        for slot, size in ((F_SAMPLE, 3 * dof), (F_TERMS, 2 * dof), (F_OBSERVER, 3 * dof + n), (F_SCORES, outputs),
                           (F_NOVELTY, n), (F_V, 2 * n + 1), (F_A_EXT, 2 * n + 2), (F_Z, m + 1)):
            packed.add(slot, np.zeros(size))
        packed.add(I_TREE, model.ints, np.int64)
        packed.add(I_MONITORED, self.joints, np.int64)
        packed.add(I_STATE, np.zeros(STATE), np.int64)
        packed.add(I_RUNS, runs, np.int64)  # last: the kernel takes the rest of the array
        self._f, self._i = packed.arrays()
        self._f[header[F_V] + 2 * n] = self._f[header[F_A_EXT] + 2 * n + 1] = self._f[header[F_Z] + m] = 1.0
        sample = self._f[header[F_SAMPLE]:header[F_SAMPLE] + 3 * dof]
        self._q, self._qd, self._tau = sample[:dof], sample[dof:2 * dof], sample[2 * dof:]
        self.state = self._i[header[I_STATE]:header[I_STATE] + STATE]
        self.run_lengths = self._i[header[I_RUNS]:]
        self.scores = torch.from_numpy(self._f[header[F_SCORES]:header[F_SCORES] + outputs])
        self.novelty = torch.from_numpy(self._f[header[F_NOVELTY]:header[F_NOVELTY] + n])
        self._observer = self._f[header[F_OBSERVER]:header[F_OBSERVER] + 3 * dof + n]
        self.reset()

    def reset(self) -> None:
        """Forget all samples: the next step is a first step again."""
        self._observer[:] = 0.0
        self.state[:] = 0
        self.run_lengths[:] = 0
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> int:
        """One sample (all `dof` joints, numeric numpy arrays) → 0 none, k fault k, −1 not assessed."""
        self._q[:] = q
        self._qd[:] = qd
        self._tau[:] = tau
        return self._step(self._f, self._i)
