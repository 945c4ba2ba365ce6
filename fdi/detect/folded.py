"""The detector's folded arithmetic: its float64 constants, batched (`Detector.detect`, and the
ONNX export on a batch of one) and one sample at a time on preallocated buffers (`Monitor`).

Folding, done once from the trained modules:
- the residual generator's `FeatureMap` (`fdi.residuals`): features f = M·V + m0 of its pattern
  vectors V; for the paper's MLP, V = [h, x(t−1), θ̇(t)], h the last of its folded hidden layers
  (`MLPResidual.hidden_layers`, which `MLPStepProgram` runs) and x = (θ, θ̇, τ) of the monitored
  joints;
- for the scores, the RBFN radii and the centres' mean (subtracted, as `fdi.rbf.network` does,
  to keep the cancellation in |a|² + |c|² − 2a·c small) go into that map too: a = A·V + a0; the
  units' squared distances (with the Cauchy +1, negated for the Gaussian) are one product
  z = [αC, −α/2, c0]·[a, |a|², 1], α = −2 (Cauchy) or 2 (Gaussian), so no bias is broadcast.

A sample then costs five matrix-vector products and two element-wise ops. The batched form runs
them as torch ops (`pattern_scores`), which the export traces (`fdi.detect.export`); the
one-sample form of the eager `Monitor` runs them in numpy (a numpy call on such small vectors
costs less than an eager torch op; docs/benchmarks.md), each bias the weight of a constant 1 ending its input
buffer so that a layer is one product. All use the same constants; they differ only by the
rounding of other kernels and summation orders (scores within ~3e-14 of each other on the
synthetic detectors of the tests), never by the arithmetic.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from fdi.detect.rule import NOT_ASSESSED, step_decision
from fdi.detect.spec import DetectorSpec
from fdi.residuals.base import FeatureMap, ResidualStream
from fdi.residuals.mlp_residual import HiddenLayers, run_numpy_layers, with_bias

DTYPE = torch.float64
CHUNK_ELEMENTS = 1 << 18  # rows per chunk × centres: a (rows, centres) block of 2 MiB, about L2


@dataclass(frozen=True)
class FoldedRBFN:
    """RBFN on V, folded: a = A·V + a0; z = centers·[a, |a|², 1]; scores = φ(z)·W + offset."""
    A: torch.Tensor              # (2n, H + 4n): M divided by the radii
    a0: torch.Tensor             # (2n,): m0 divided by the radii, minus the centres' mean
    centers: torch.Tensor        # (m, 2n + 2): [αc, −α/2, |c|² + 1] (Cauchy), [αc, −α/2, −|c|²] (Gaussian)
    cauchy: bool                 # φ = reciprocal (Cauchy) or exp (Gaussian)
    weights_t: torch.Tensor      # (K, m)
    offset: torch.Tensor         # (K,)


def fold_rbfn(fm: FeatureMap, rbfn: nn.Module) -> FoldedRBFN:
    """The folded form of an `fdi.rbf.RBFN` (Cauchy or Gaussian units, with or without offset)
    applied to the features of `fm`."""
    inv_radii = 1.0 / rbfn.radii.to(DTYPE)
    centers = rbfn.centers.to(DTYPE) * inv_radii
    shift = centers.mean(0) if centers.shape[0] else torch.zeros_like(inv_radii)
    centers = centers - shift
    sq = (centers * centers).sum(1)
    cauchy = rbfn.basis == "cauchy"
    alpha = -2.0 if cauchy else 2.0  # a power of two: αc is exact
    m = centers.shape[0]
    extended = torch.cat([alpha * centers, torch.full((m, 1), -alpha / 2, dtype=DTYPE),
                          (sq + 1.0 if cauchy else -sq)[:, None]], 1)
    return FoldedRBFN(A=fm.M * inv_radii[:, None], a0=fm.m0 * inv_radii - shift, centers=extended, cauchy=cauchy,
                weights_t=rbfn.weights.to(DTYPE).T.contiguous(), offset=rbfn.offset.to(DTYPE))


# ------------------------------------------------------------------------------------ batched
def batch_scores(head: FoldedRBFN, V: torch.Tensor) -> torch.Tensor:
    """RBFN outputs `(N, K)` of pattern vectors `(N, H + 4n)`, in chunks of rows (functional ops
    only: the ONNX export traces this on one row)."""
    rows = max(1, CHUNK_ELEMENTS // max(1, head.centers.shape[0]))
    if V.shape[0] <= rows:
        return _chunk_scores(head, V)
    return torch.cat([_chunk_scores(head, V[start:start + rows]) for start in range(0, V.shape[0], rows)])


def _chunk_scores(head: FoldedRBFN, V: torch.Tensor) -> torch.Tensor:
    a = torch.addmm(head.a0, V, head.A.T)
    a = torch.cat([a, (a * a).sum(-1, keepdim=True), torch.ones_like(a[:, :1])], -1)
    z = a @ head.centers.T
    z = z.reciprocal_() if head.cauchy else z.exp_()
    return torch.addmm(head.offset, z, head.weights_t.T)


def pattern_scores(fm: FeatureMap, head: FoldedRBFN, V: torch.Tensor,
                   finite: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Scores `(..., K)` and novelty `(..., n)` (|residual input|, the unknown-fault rule's and the
    residual gate's) of pattern vectors V `(N, d)`, shaped as `finite` `(...)` (whether each
    pattern's inputs are assessable); NaN where not assessed (`finite` False or scores overflow)."""
    s = batch_scores(head, V).reshape(*finite.shape, -1)
    n = len(fm.joints)
    novelty = torch.addmm(fm.m0[:n], V, fm.M[:n].T).abs().reshape(*finite.shape, n)
    assessed = (finite & torch.isfinite(s).all(-1)).unsqueeze(-1)
    return s.masked_fill(~assessed, math.nan), novelty.masked_fill(~assessed, math.nan)


# ------------------------------------------------------------------------------------ one sample
def rule_state(spec: DetectorSpec, n_outputs: int) -> tuple[float, float, bool, list[int]]:
    """What a step program keeps of the spec's rule for `step_decision`: the unknown threshold (inf
    without the unknown-fault rule), the residual gate (0 without), whether a step needs the novelty
    at all, and zeroed run lengths (the outputs', then with the unknown-fault rule the joints')."""
    unknown = spec.unknown_threshold is not None
    return (spec.unknown_threshold if unknown else math.inf,
            0.0 if spec.residual_gate is None else spec.residual_gate,
            unknown or spec.residual_gate is not None,
            [0] * (n_outputs + (len(spec.joints) if unknown else 0)))


class FoldedRBFNStep:
    """The folded head on one pattern vector in numpy, on preallocated buffers; `scores` is the
    caller's (a numpy view of its scores tensor)."""

    def __init__(self, head: FoldedRBFN, scores: np.ndarray) -> None:
        n2, m = head.A.shape[0], head.centers.shape[0]
        self.A = with_bias(head.A, head.a0)
        self.centers = head.centers.contiguous().numpy()
        self.weights = with_bias(head.weights_t, head.offset)
        self.cauchy = head.cauchy
        self.a_ext = np.ones(n2 + 2)  # [a, |a|², 1]
        self.a, self.square = self.a_ext[:n2], n2
        self.z_ext = np.ones(m + 1)   # [φ(z), 1]
        self.z = self.z_ext[:m]
        self.scores = scores

    def score(self, v: np.ndarray) -> list[float]:
        """RBFN outputs of the pattern vector V given as [V, 1] `(d + 1,)` (into `scores`)."""
        a, z = self.a, self.z
        np.dot(self.A, v, out=a)
        self.a_ext[self.square] = a.dot(a)
        np.dot(self.centers, self.a_ext, out=z)
        if self.cauchy:
            np.reciprocal(z, out=z)
        else:
            np.exp(z, out=z)
        np.dot(self.weights, self.z_ext, out=self.scores)
        return self.scores.tolist()


def novelty_into(weight: np.ndarray, novelty: np.ndarray, v: np.ndarray) -> list[float]:
    """novelty = |weight·v| (the unknown-fault rule's |residual inputs|, v ending with its 1)."""
    np.dot(weight, v, out=novelty)
    np.abs(novelty, out=novelty)
    return novelty.tolist()


class MLPStepProgram:
    """The monitor's state and one-sample step on preallocated float64 buffers, for the MLP generator.

    Buffer layout: V[c] = [h (H), x(t−1) (3n), θ̇(t) (n), 1] for parity c; the sample of step t is
    written to V[1−c]'s x slot (it is step t+1's x(t−1)) and its θ̇ also to V[c]'s θ̇ slot, so no
    state is copied between steps. The `Monitor` writes the sample with numpy and calls `advance`,
    which scores it with numpy products on the same buffers. Everything is a plain attribute for
    cheap attribute access in Python.
    """

    NOT_ASSESSED = NOT_ASSESSED
    # state: [parity c, previous sample finite (0/1), started (0/1), samples seen, not assessed]
    PARITY, PREVIOUS_OK, STARTED, SAMPLES, UNASSESSED = range(5)

    def __init__(self, fm: FeatureMap, hidden: HiddenLayers, head: FoldedRBFN, spec: DetectorSpec) -> None:
        n, H = len(fm.joints), fm.M.shape[1] - 4 * len(fm.joints)
        self.dof, self.n_consecutive, self.threshold = spec.dof, spec.n_consecutive, spec.threshold
        self.unknown_consecutive = spec.unknown_consecutive
        self.robot, self.joints, self.activation = spec.robot, list(fm.joints), hidden.activation
        K = head.offset.shape[0]
        d = H + 4 * n
        self.V = torch.zeros(2, d + 1, dtype=DTYPE)
        self.V[:, d] = 1.0  # the constant input of the numpy layers' biases
        self.x_next = [self.V[1, H:H + 3 * n], self.V[0, H:H + 3 * n]]
        self.qd_now = [self.V[0, H + 3 * n:d], self.V[1, H + 3 * n:d]]
        self.scores = torch.full((K,), math.nan, dtype=DTYPE)
        self.state = [0, 0, 0, 0, 0]
        # the unknown-fault rule and the residual gate read novelty = |residual inputs| = |M[:n]·V + m0[:n]|
        self.unknown_threshold, self.residual_gate, self.needs_novelty, self.run_lengths = rule_state(spec, K)
        self.novelty = torch.full((n,), math.nan, dtype=DTYPE)
        # per parity, the hidden layers from [x(t−1), θ̇(t), 1] to h; the head; the novelty map
        rows = self.V.numpy()
        self.numpy_layers = [hidden.numpy_layers(rows[c, H:], rows[c, :H]) for c in range(2)]
        self.numpy_rows = [rows[0], rows[1]]
        self.numpy_head = FoldedRBFNStep(head, self.scores.numpy())
        self.numpy_novelty = with_bias(fm.M[:n], fm.m0[:n]), self.novelty.numpy()

    def reset(self) -> None:
        """Forget all samples: the next step is a first step again."""
        self.state[:] = [0] * len(self.state)
        self.run_lengths[:] = [0] * len(self.run_lengths)
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)

    def advance(self, sample_ok: bool, qd_ok: bool) -> int:
        """Decide on the sample just written (its x into `x_next[c]`, its θ̇ into `qd_now[c]`).

        sample_ok: all its monitored values are finite; qd_ok: its monitored θ̇ are.
        """
        state = self.state
        c = state[self.PARITY]
        previous_ok, started = state[self.PREVIOUS_OK] == 1, state[self.STARTED] == 1
        state[self.PARITY] = 1 - c
        state[self.PREVIOUS_OK] = 1 if sample_ok else 0
        state[self.STARTED] = 1
        state[self.SAMPLES] += 1
        if not started:
            return 0
        if previous_ok and qd_ok:
            run_numpy_layers(self.numpy_layers[c], self.activation)
            scores = self.numpy_head.score(self.numpy_rows[c])
            if all(map(math.isfinite, scores)):
                novelty = novelty_into(*self.numpy_novelty, self.numpy_rows[c]) if self.needs_novelty else []
                return step_decision(scores, self.run_lengths, self.n_consecutive, self.threshold,
                                     novelty, self.unknown_threshold, self.residual_gate, self.unknown_consecutive)
        state[self.UNASSESSED] += 1
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)
        return self.NOT_ASSESSED


class ResidualStepProgram:
    """One sample at a time for a generator without a folded step (the model-based ones): its
    `ResidualStream` gives the residual (numpy), `FoldedRBFNStep` scores V = [residual, θ̇] as `detect`
    does. Same state layout and attributes as `MLPStepProgram`, for `Monitor`."""

    NOT_ASSESSED = NOT_ASSESSED
    PARITY, PREVIOUS_OK, STARTED, SAMPLES, UNASSESSED = MLPStepProgram.PARITY, MLPStepProgram.PREVIOUS_OK, \
        MLPStepProgram.STARTED, MLPStepProgram.SAMPLES, MLPStepProgram.UNASSESSED

    def __init__(self, stream: ResidualStream, fm: FeatureMap, head: FoldedRBFN, spec: DetectorSpec) -> None:
        self.stream = stream
        self.dof, self.joints, self.robot = spec.dof, list(spec.joints), spec.robot
        self.n_consecutive, self.threshold = spec.n_consecutive, spec.threshold
        self.unknown_consecutive = spec.unknown_consecutive
        n, K = len(self.joints), head.offset.shape[0]
        self.v = np.ones(2 * n + 1)  # [residual, θ̇, 1]
        self.residual, self.qd_now = self.v[:n], self.v[n:2 * n]
        self.unknown_threshold, self.residual_gate, self.needs_novelty, self.run_lengths = rule_state(spec, K)
        self.scores = torch.full((K,), math.nan, dtype=DTYPE)
        self.novelty = torch.full((n,), math.nan, dtype=DTYPE)
        self.head = FoldedRBFNStep(head, self.scores.numpy())
        self.novelty_map = with_bias(fm.M[:n], fm.m0[:n]), self.novelty.numpy()
        self.state = [0, 0, 0, 0, 0]

    def reset(self) -> None:
        self.stream.reset()
        self.state = [0, 0, 0, 0, 0]
        self.run_lengths = [0] * len(self.run_lengths)
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> int:
        """One sample (all `dof` joints, float64 numpy) → 0 none, k fault k, −1 not assessed."""
        self.state[self.SAMPLES] += 1
        r = self.stream.step(q, qd, tau)
        if r is None:
            return 0
        self.residual[:] = r
        self.qd_now[:] = qd[self.joints]
        scores = self.head.score(self.v)
        if all(map(math.isfinite, scores)):  # a NaN residual (pattern not assessable) gives NaN scores
            novelty = novelty_into(*self.novelty_map, self.v) if self.needs_novelty else []
            return step_decision(scores, self.run_lengths, self.n_consecutive, self.threshold,
                                 novelty, self.unknown_threshold, self.residual_gate, self.unknown_consecutive)
        self.state[self.UNASSESSED] += 1
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)
        return self.NOT_ASSESSED
