"""Tolerances of the suite's comparisons of floats from two code paths, named once (docs/testing.md).

Bitwise equality (`torch.equal`, `==`, `Runs.__eq__`) is kept where both sides run the same ops on
the same data in one process with one thread count: a rerun with the same seed, a save/load or
cache round trip, a copy or slice, a value exact by design (a locked joint's q̇ = 0). Two paths of
one computation round differently: batched against one run (torch's vectorised and scalar loops
and the BLAS's kernels are chosen by shape, so a value's place in a batch can decide how it is
computed), matrix-matrix against matrix-vector products, numpy against torch, other CPUs, BLAS
builds and thread counts. Each float64 op then differs by an ulp or so (1.1e-16 relative), and the
ops that follow carry it on; these bounds are 30 times or more what was measured with other
kernels and thread counts (docs/testing.md).
"""

from __future__ import annotations

import torch

ROUNDING = 1e-12
"""Absolute, for float64 values of order 1 after hundreds of ops by two paths: detector features
and scores (a batch against one run, `Monitor.step` against `detect`), simulated states over tens
of samples (a batch against its runs one by one, two runs of one batch), an RBF fit from batches
against one from the concatenated data."""

DYNAMICS_RTOL = 1e-14
"""Relative to each sample's largest value: one evaluation of the rigid-body dynamics (tens of
ops) by two paths: a batch against one sample, chunked against whole batches."""

REORDERED_RTOL = 1e-12
"""Relative to each sample's largest value: the same formulas in another operation order (the
compiled numba kernels against the torch path, one state or a batch, and the simulations they
integrate); forward dynamics passes the differences through M⁻¹, so they grow with its condition."""


def assert_clear_of_threshold(scores: torch.Tensor, threshold: float, margin: float = ROUNDING) -> None:
    """Decisions of two paths may be compared exactly only if no finite score lies within the
    paths' rounding of the threshold (else the rule may rightly decide either way)."""
    finite = scores[scores.isfinite()]
    gap = float((finite - threshold).abs().min())
    assert gap > margin, (f"a score lies {gap:.1e} from the threshold {threshold}: the test data cannot "
                          "tell the paths apart")


def threshold_between(values: torch.Tensor, low: float = 0.6, high: float = 0.95) -> float:
    """A threshold inside the widest gap between the finite `values` ranked from quantile `low` to
    `high`: some values lie above it, and none within rounding of it."""
    v = values[values.isfinite()].flatten().sort().values
    v = v[int(low * len(v)):int(high * len(v))]
    i = int((v[1:] - v[:-1]).argmax())
    return float(v[i] + v[i + 1]) / 2
