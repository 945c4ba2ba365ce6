"""The compiled step of `MomentumStepProgram` (numba, with `fdi.robots.kernels.jit`'s cache; imported
on first use by `MomentumStepProgram`).

`step(f, i)` works on the packed float64 and int64 arrays (`momentum_layout`): the sample in
F_SAMPLE, the state in F_OBSERVER, F_SCORES, F_NOVELTY, I_STATE and I_RUNS, updated in place; it
returns the code of `Monitor.step`. Numba's disk cache keys a kernel by its own file and bytecode,
not by the files of the functions it calls; `step` closes over a digest of fdi/robots/kernels.py,
which that key hashes, so an edit of the dynamics recompiles it rather than loading stale machine
code.
"""

import hashlib
from pathlib import Path

import numpy as np

from fdi.detect.momentum_layout import (BAND, BAND_VELOCITY, CAUCHY, CENTERS, DEADZONE, DOF, DT, F_A, F_A_EXT,
                                        F_CENTERS, F_DECAY, F_JOINTS, F_MOTION, F_NOVELTY, F_NOVELTY_MAP,
                                        F_OBSERVER, F_REST, F_SAMPLE, F_SCORES, F_SETTINGS, F_TERMS, F_V, F_WEIGHTS,
                                        F_WORLD, F_Z, I_MONITORED, I_RUNS, I_STATE, I_TREE, K, N, NEEDS_NOVELTY,
                                        NO_BAND, N_CONSECUTIVE, PREVIOUS_OK, RESIDUAL_GATE, SAMPLES, STARTED, STATE,
                                        THRESHOLD, UNASSESSED, UNKNOWN, UNKNOWN_CONSECUTIVE, UNKNOWN_THRESHOLD)
from fdi.detect.rule import NOT_ASSESSED
from fdi.robots import kernels
from fdi.robots.kernels import jit, state_momentum_terms
from fdi.robots.layout import WIDTH


@jit
def _outputs(values, runs, first, n_consecutive, threshold):
    """`fdi.detect.rule._step_outputs`: the run lengths runs[first:first + len(values)] and the
    (1-based) output declared."""
    alarm, best = 0, 0.0
    for k in range(values.shape[0]):
        run = runs[first + k] + 1 if values[k] > threshold else 0
        runs[first + k] = run
        if run >= n_consecutive and (alarm == 0 or values[k] > best):
            alarm, best = k + 1, values[k]
    return alarm


def _build(kernels_digest: int):
    """The step kernel of this build of fdi/robots/kernels.py (module docstring)."""

    @jit
    def step(f, i):
        kernels_digest  # noqa: B018 - a closure variable: numba's cache key hashes it
        dof, n, outputs, m = i[DOF], i[N], i[K], i[CENTERS]
        q, qd, tau = f[i[F_SAMPLE]:i[F_SAMPLE] + dof], f[i[F_SAMPLE] + dof:i[F_SAMPLE] + 2 * dof], \
            f[i[F_SAMPLE] + 2 * dof:i[F_SAMPLE] + 3 * dof]
        p, drift = f[i[F_TERMS]:i[F_TERMS] + dof], f[i[F_TERMS] + dof:i[F_TERMS] + 2 * dof]
        o = i[F_OBSERVER]  # r, p and β of the previous sample (dof each), its monitored |q̇| (n)
        r, p_last, beta_last, speed = f[o:o + dof], f[o + dof:o + 2 * dof], f[o + 2 * dof:o + 3 * dof], \
            f[o + 3 * dof:o + 3 * dof + n]
        settings, decay = f[i[F_SETTINGS]:i[F_SETTINGS] + 5], f[i[F_DECAY]:i[F_DECAY] + dof]
        joints = i[i[I_MONITORED]:i[I_MONITORED] + n]
        state, runs = i[i[I_STATE]:i[I_STATE] + STATE], i[i[I_RUNS]:]
        scores, novelty = f[i[F_SCORES]:i[F_SCORES] + outputs], f[i[F_NOVELTY]:i[F_NOVELTY] + n]

        state[SAMPLES] += 1
        finite, tau_ok = True, True
        for j in range(dof):
            finite = finite and np.isfinite(q[j]) and np.isfinite(qd[j])
            tau_ok = tau_ok and np.isfinite(tau[j])
        started, previous_ok = state[STARTED] == 1, state[PREVIOUS_OK] == 1
        state[STARTED], state[PREVIOUS_OK] = 1, 1 if finite and tau_ok else 0
        if finite:
            tree = i[i[I_TREE]:i[I_TREE] + 2 * dof].reshape((2, dof))
            robot = f[i[F_JOINTS]:i[F_JOINTS] + dof * WIDTH].reshape((dof, WIDTH))
            state_momentum_terms(tree, robot, f[i[F_WORLD]:i[F_WORLD] + 4], q, qd, p, drift)
        assessed = started and previous_ok and finite
        if assessed:
            for j in range(dof):
                r[j] = decay[j] * r[j] + (1 - decay[j]) * ((p[j] - p_last[j]) / settings[DT] - beta_last[j])
        else:
            r[:] = 0.0
        if finite and tau_ok:
            for j in range(dof):
                p_last[j], beta_last[j] = p[j], tau[j] + drift[j]
        v = f[i[F_V]:i[F_V] + 2 * n + 1]  # [residual, θ̇, 1]
        band, rest, motion = i[BAND], f[i[F_REST]:i[F_REST] + n], f[i[F_MOTION]:i[F_MOTION] + n]
        for j in range(n):
            now = abs(qd[joints[j]])
            if band != NO_BAND:  # the band at min(|q̇(i)|, |q̇(i+1)|)
                b = rest[j] * np.exp(-(min(speed[j], now) / settings[BAND_VELOCITY]) ** 2)
                x = r[joints[j]]
                v[j] = x - min(max(x, -b), b) if band == DEADZONE else x * motion[j] / (motion[j] + b)
            else:
                v[j] = r[joints[j]]
            v[n + j] = qd[joints[j]]
            speed[j] = now
        if not started:
            return 0
        if assessed:
            d = 2 * n + 1
            A = f[i[F_A]:i[F_A] + 2 * n * d].reshape((2 * n, d))
            a = f[i[F_A_EXT]:i[F_A_EXT] + 2 * n + 2]  # [a, |a|², 1]
            square = 0.0
            for row in range(2 * n):
                s = 0.0
                for col in range(d):
                    s += A[row, col] * v[col]
                a[row] = s
                square += s * s
            a[2 * n] = square
            e = 2 * n + 2
            centers = f[i[F_CENTERS]:i[F_CENTERS] + m * e].reshape((m, e))
            z = f[i[F_Z]:i[F_Z] + m + 1]  # [φ(z), 1]
            for u in range(m):
                s = 0.0
                for col in range(e):
                    s += centers[u, col] * a[col]
                z[u] = 1.0 / s if i[CAUCHY] else np.exp(s)
            weights = f[i[F_WEIGHTS]:i[F_WEIGHTS] + outputs * (m + 1)].reshape((outputs, m + 1))
            for k in range(outputs):
                s = 0.0
                for u in range(m + 1):
                    s += weights[k, u] * z[u]
                scores[k] = s
                assessed = assessed and np.isfinite(s)
        if not assessed:
            state[UNASSESSED] += 1
            scores[:] = np.nan
            novelty[:] = np.nan
            return NOT_ASSESSED
        evident = True
        if i[NEEDS_NOVELTY]:
            nmap = f[i[F_NOVELTY_MAP]:i[F_NOVELTY_MAP] + n * (2 * n + 1)].reshape((n, 2 * n + 1))
            for j in range(n):
                s = 0.0
                for col in range(2 * n + 1):
                    s += nmap[j, col] * v[col]
                novelty[j] = abs(s)
            gate = settings[RESIDUAL_GATE]
            if gate > 0.0:
                evident = False
                for j in range(n):
                    evident = evident or novelty[j] >= gate
        threshold = settings[THRESHOLD] if evident else np.inf
        alarm = _outputs(scores, runs, 0, i[N_CONSECUTIVE], threshold)
        if i[UNKNOWN]:
            unknown = _outputs(novelty, runs, outputs, i[UNKNOWN_CONSECUTIVE], settings[UNKNOWN_THRESHOLD])
            if alarm == 0 and unknown > 0:
                alarm = outputs + unknown
        return alarm

    return step


step = _build(int.from_bytes(hashlib.sha256(Path(kernels.__file__).read_bytes()).digest()[:7], "little"))
