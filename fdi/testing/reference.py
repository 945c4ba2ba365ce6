"""Direct numpy implementations of the centre-selection methods: slow on purpose, written from the
definitions, independent of the torch code. The tests compare against them and
`scripts/benchmarks/rbf.py` times them.

- Forward Selection: at every step, refit the least-squares model with each remaining candidate
  added and keep the one with the smallest sse (no orthogonalisation, no updates).
- Model-selection criteria from the projection P = I − H(HᵀH)⁻¹Hᵀ itself.
- SOM: one pattern at a time, one class after another (eqs. 9 and 10 as written).
"""

from __future__ import annotations

import numpy as np


def cauchy_column(X: np.ndarray, center: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Activation of one Cauchy unit at every row of X."""
    return 1.0 / (1.0 + (((X - center) / radii) ** 2).sum(1))


def naive_fs_step(X: np.ndarray, Y: np.ndarray, radii: np.ndarray, selected: list[int],
                  candidates: np.ndarray, bias: bool = False) -> tuple[int, float]:
    """The candidate (row of X) whose addition to `selected` gives the smallest refitted sse."""
    base = [np.ones(len(X))] if bias else []
    base += [cauchy_column(X, X[j], radii) for j in selected]
    best, best_sse = -1, np.inf
    for j in candidates:
        if j in selected:
            continue
        H = np.column_stack(base + [cauchy_column(X, X[j], radii)])
        W = np.linalg.lstsq(H, Y, rcond=None)[0]
        sse = float(((Y - H @ W) ** 2).sum())
        if sse < best_sse:
            best, best_sse = int(j), sse
    return best, best_sse


def naive_forward_selection(X: np.ndarray, Y: np.ndarray, radii: np.ndarray, n_steps: int,
                            bias: bool = False) -> list[int]:
    """`n_steps` of Forward Selection by refitting every candidate at every step."""
    selected: list[int] = []
    for _ in range(n_steps):
        selected.append(naive_fs_step(X, Y, radii, selected, np.arange(len(X)), bias)[0])
    return selected


def criteria_direct(H: np.ndarray, Y: np.ndarray) -> dict[str, float]:
    """Orr's UEV, FPE, GCV, BIC and the sse from P = I − H(HᵀH)⁻¹Hᵀ for an unregularised model."""
    p = len(H)
    P = np.eye(p) - H @ np.linalg.solve(H.T @ H, H.T)
    yPPy = float(np.trace(Y.T @ P @ P @ Y))
    trP = float(np.trace(P))
    gamma = p - trP
    return {"sse": yPPy, "uev": yPPy / trP, "fpe": (p + gamma) * yPPy / (p * trP),
            "gcv": p * yPPy / trP ** 2, "bic": (p + (np.log(p) - 1) * gamma) * yPPy / (p * trP)}


def naive_som(X: np.ndarray, labels: np.ndarray, radii: np.ndarray, order: np.ndarray,
              alpha: np.ndarray, sigma: np.ndarray, prune_distance: float) -> np.ndarray:
    """The paper's per-class SOM, pattern by pattern; order[k, t] indexes class k's patterns
    (classes in increasing label order). Merging: leader clustering in R-scaled units."""
    pooled = []
    for k, label in enumerate(np.unique(labels)):
        patterns = X[labels == label] / radii
        units = patterns.copy()
        for t in range(order.shape[1]):
            x = patterns[order[k, t]]
            winner = np.argmin(((units - x) ** 2).sum(1))
            d2 = ((units - units[winner]) ** 2).sum(1)
            beta = np.where(d2 < sigma[t] ** 2, 1.0 / (1.0 + d2), 0.0)
            units += alpha[t] * beta[:, None] * (x - units)
        remaining = np.arange(len(units))
        while len(remaining):
            near = ((units[remaining] - units[remaining[0]]) ** 2).sum(1) < prune_distance ** 2
            near[0] = True
            pooled.append(units[remaining[near]].mean(0) * radii)
            remaining = remaining[~near]
    return np.array(pooled)
