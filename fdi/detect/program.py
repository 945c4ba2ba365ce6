"""The detector's arithmetic as float64 constants, batched (`Detector.detect`) and one sample at a
time on preallocated buffers (`Monitor`, and `Detector.export` as TorchScript).

Folding, done once from the trained modules:
- the residual generator's `FeatureMap` (`fdi.residuals`): features f = M·V + m0 of its pattern
  vectors V; for the paper's MLP, V = [h, x(t−1), θ̇(t)], h the last hidden layer and
  x = (θ, θ̇, τ) of the monitored joints;
- for the scores, the RBFN radii and the centres' mean (subtracted, as `fdi.rbf.network` does,
  to keep the cancellation in |a|² + |c|² − 2a·c small) go into that map too: a = A·V + a0; the
  units' squared distances (with the Cauchy +1, negated for the Gaussian) are one product
  z = [αC, −α/2, c0]·[a, |a|², 1], α = −2 (Cauchy) or 2 (Gaussian), so no bias is broadcast.

A sample then costs five matrix-vector products and two element-wise ops. The batched form runs
them as torch ops; the one-sample form of the eager `Monitor` runs them in numpy (a numpy call on
these small vectors costs ~1 µs, an eager torch op ~2-3 µs), each bias the weight of a constant 1
ending its input buffer so that a layer is one product; the exported program (TorchScript) runs the
torch ops of `StepProgram.score`. All use the same constants; they differ only by the rounding of
other kernels and summation orders (scores within ~3e-14 of each other on the synthetic detectors
of the tests), never by the arithmetic.
"""

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from fdi.detect.rule import NOT_ASSESSED, step_decision
from fdi.detect.spec import DetectorSpec
from fdi.residuals.base import FeatureMap, ResidualStream
from fdi.residuals.mlp import activate_, numpy_layers, run_numpy_layers, with_bias

DTYPE = torch.float64
CHUNK_ELEMENTS = 1 << 18  # rows per chunk × centres: a (rows, centres) block of 2 MiB, about L2


@dataclass(frozen=True)
class Head:
    """RBFN on V, folded: a = A·V + a0; z = centers·[a, |a|², 1]; scores = φ(z)·W + offset."""
    A: torch.Tensor              # (2n, H + 4n): M divided by the radii
    a0: torch.Tensor             # (2n,): m0 divided by the radii, minus the centres' mean
    centers: torch.Tensor        # (m, 2n + 2): [αc, −α/2, |c|² + 1] (Cauchy), [αc, −α/2, −|c|²] (Gaussian)
    cauchy: bool                 # φ = reciprocal (Cauchy) or exp (Gaussian)
    weights_t: torch.Tensor      # (K, m)
    offset: torch.Tensor         # (K,)


def fold_head(fm: FeatureMap, rbfn: nn.Module) -> Head:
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
    return Head(A=fm.M * inv_radii[:, None], a0=fm.m0 * inv_radii - shift, centers=extended, cauchy=cauchy,
                weights_t=rbfn.weights.to(DTYPE).T.contiguous(), offset=rbfn.offset.to(DTYPE))


# ------------------------------------------------------------------------------------ batched
def batch_scores(head: Head, V: torch.Tensor) -> torch.Tensor:
    """RBFN outputs `(N, K)` of pattern vectors `(N, H + 4n)`, in chunks of rows."""
    out = V.new_empty(V.shape[0], head.offset.shape[0])
    rows = max(1, CHUNK_ELEMENTS // max(1, head.centers.shape[0]))
    for start in range(0, V.shape[0], rows):
        a = torch.addmm(head.a0, V[start:start + rows], head.A.T)
        a = torch.cat([a, (a * a).sum(-1, keepdim=True), torch.ones_like(a[:, :1])], -1)
        z = a @ head.centers.T
        z = z.reciprocal_() if head.cauchy else z.exp_()
        torch.addmm(head.offset, z, head.weights_t.T, out=out[start:start + rows])
    return out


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


class HeadStep:
    """The folded head on one pattern vector in numpy, on preallocated buffers; `scores` is the
    caller's (a numpy view of its scores tensor)."""

    def __init__(self, head: Head, scores: np.ndarray) -> None:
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


class StepProgram(nn.Module):
    """The monitor's state and one-sample step on preallocated float64 buffers (TorchScript-able).

    Buffer layout: V[c] = [h (H), x(t−1) (3n), θ̇(t) (n), 1] for parity c; the sample of step t is
    written to V[1−c]'s x slot (it is step t+1's x(t−1)) and its θ̇ also to V[c]'s θ̇ slot, so no
    state is copied between steps. `advance` is shared by the eager `Monitor` (which writes the
    sample with numpy and scores it with `score_numpy`) and `forward` (the exported step, which
    writes it and scores it with torch ops, `score`); both work on the same buffers.
    Everything is a plain attribute (no registered buffers) for cheap attribute access in Python.
    """

    NOT_ASSESSED = NOT_ASSESSED
    # state: [parity c, previous sample finite (0/1), started (0/1), samples seen, not assessed]
    PARITY, PREVIOUS_OK, STARTED, SAMPLES, UNASSESSED = range(5)
    __constants__ = ["NOT_ASSESSED", "PARITY", "PREVIOUS_OK", "STARTED", "SAMPLES", "UNASSESSED"]
    # TorchScript types of the list attributes (lists of views: index c = parity)
    joints: list[int]
    faults: list[str]
    joint_names: list[str]
    weights: list[torch.Tensor]
    biases: list[torch.Tensor]
    rows: list[torch.Tensor]
    x_next: list[torch.Tensor]
    q_next: list[torch.Tensor]
    qd_next: list[torch.Tensor]
    tau_next: list[torch.Tensor]
    qd_now: list[torch.Tensor]
    layer_in: list[torch.Tensor]   # index c·layers + i: input of hidden layer i for parity c
    layer_out: list[torch.Tensor]
    state: list[int]
    run_lengths: list[int]
    no_novelty: list[float]

    def __init__(self, fm: FeatureMap, head: Head, spec: DetectorSpec) -> None:
        super().__init__()
        n, H = len(fm.joints), fm.M.shape[1] - 4 * len(fm.joints)
        self.dof, self.n, self.n_consecutive, self.threshold = spec.dof, n, spec.n_consecutive, spec.threshold
        self.robot, self.dt, self.faults = spec.robot, spec.dt, list(spec.faults)
        self.joint_names = list(spec.joint_names or [])
        self.joints = list(fm.joints)
        self.joint_index = torch.tensor(fm.joints, dtype=torch.long)
        self.activation = fm.activation
        self.weights = [w.contiguous() for w in fm.weights]
        self.biases = list(fm.biases)
        self.A, self.a0, self.centers = head.A.contiguous(), head.a0, head.centers.contiguous()
        self.cauchy = head.cauchy
        self.weights_t, self.offset = head.weights_t, head.offset
        K, m = head.offset.shape[0], head.centers.shape[0]

        d = H + 4 * n
        self.V = torch.zeros(2, d + 1, dtype=DTYPE)
        self.V[:, d] = 1.0  # the constant input of the numpy layers' biases
        self.rows = [self.V[0, :d], self.V[1, :d]]
        self.x_next = [self.V[1, H:H + 3 * n], self.V[0, H:H + 3 * n]]
        self.q_next = [v[:n] for v in self.x_next]
        self.qd_next = [v[n:2 * n] for v in self.x_next]
        self.tau_next = [v[2 * n:] for v in self.x_next]
        self.qd_now = [self.V[0, H + 3 * n:d], self.V[1, H + 3 * n:d]]
        hidden = [torch.zeros(w.shape[0], dtype=DTYPE) for w in fm.weights[:-1]]
        self.layer_in, self.layer_out = [], []
        for c in range(2):
            self.layer_in += [self.V[c, H:H + 3 * n]] + hidden
            self.layer_out += hidden + [self.V[c, :H]]
        self.a_ext = torch.ones(2 * n + 2, dtype=DTYPE)  # [a, |a|², 1]
        self.a, self.aa = self.a_ext[:2 * n], self.a_ext[2 * n:2 * n + 1]
        self.a_row = self.a.view(1, -1)
        self.z = torch.zeros(m, dtype=DTYPE)
        self.scores = torch.full((K,), math.nan, dtype=DTYPE)
        self.state = [0, 0, 0, 0, 0]
        # the unknown-fault rule and the residual gate read novelty = |residual inputs| = |M[:n]·V + m0[:n]|
        self.unknown_threshold, self.residual_gate, self.needs_novelty, self.run_lengths = rule_state(spec, K)
        self.N, self.n0 = fm.M[:n].contiguous(), fm.m0[:n].clone()
        self.novelty = torch.full((n,), math.nan, dtype=DTYPE)
        self.no_novelty = []
        # the numpy form on the same V (eager only; TorchScript leaves these Python attributes out):
        # per parity, the hidden layers from [x(t−1), θ̇(t), 1] to h; the head; the novelty map
        rows = self.V.numpy()
        self.numpy_layers = [numpy_layers(fm, rows[c, H:], rows[c, :H]) for c in range(2)]
        self.numpy_rows = [rows[0], rows[1]]
        self.numpy_head = HeadStep(head, self.scores.numpy())
        self.numpy_novelty = with_bias(self.N, self.n0), self.novelty.numpy()

    @torch.jit.export
    def reset(self) -> None:
        """Forget all samples: the next step is a first step again."""
        for i in range(len(self.state)):
            self.state[i] = 0
        for k in range(len(self.run_lengths)):
            self.run_lengths[k] = 0
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)

    @torch.jit.export
    def score(self, c: int) -> list[float]:
        """RBFN outputs of the pattern held in V[c] (into `scores`)."""
        layers = len(self.weights)
        for i in range(layers):
            h = self.layer_out[c * layers + i]
            torch.addmv(self.biases[i], self.weights[i], self.layer_in[c * layers + i], out=h)
            activate_(h, self.activation)
        torch.addmv(self.a0, self.A, self.rows[c], out=self.a)
        torch.addmv(self.aa, self.a_row, self.a, beta=0.0, out=self.aa)  # |a|² (dot's out= allocates)
        torch.mv(self.centers, self.a_ext, out=self.z)
        if self.cauchy:
            self.z.reciprocal_()
        else:
            self.z.exp_()
        torch.addmv(self.offset, self.weights_t, self.z, out=self.scores)
        return self.scores.tolist()

    @torch.jit.unused
    def score_numpy(self, c: int) -> list[float]:
        """`score` in numpy on the same buffers: the eager Monitor's form, in about half the time."""
        run_numpy_layers(self.numpy_layers[c], self.activation)
        return self.numpy_head.score(self.numpy_rows[c])

    @torch.jit.export
    def novelty_of(self, c: int) -> list[float]:
        """|residual inputs| of the pattern held in V[c] (into `novelty`): the unknown-fault rule's."""
        torch.addmv(self.n0, self.N, self.rows[c], out=self.novelty)
        return self.novelty.abs_().tolist()

    @torch.jit.unused
    def novelty_numpy(self, c: int) -> list[float]:
        """`novelty_of` in numpy on the same buffers (the eager Monitor's form)."""
        return novelty_into(*self.numpy_novelty, self.numpy_rows[c])

    @torch.jit.export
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
            scores = self.score(c) if torch.jit.is_scripting() else self.score_numpy(c)
            finite = True
            for s in scores:
                finite = finite and math.isfinite(s)
            if finite:
                if not self.needs_novelty:
                    novelty = self.no_novelty
                elif torch.jit.is_scripting():
                    novelty = self.novelty_of(c)
                else:
                    novelty = self.novelty_numpy(c)
                return step_decision(scores, self.run_lengths, self.n_consecutive, self.threshold,
                                     novelty, self.unknown_threshold, self.residual_gate)
        state[self.UNASSESSED] += 1
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)
        return self.NOT_ASSESSED

    def _sample(self, name: str, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 1 or x.shape[0] != self.dof:
            raise ValueError(f"{name}: expected shape ({self.dof},) (all joints of {self.robot}), "
                             f"got {x.shape}")
        return x.to(torch.float64).index_select(0, self.joint_index)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> int:
        """One sample (q, qd, tau of all `dof` joints) → 0 none, k fault k, −1 not assessed."""
        c = self.state[self.PARITY]
        self.q_next[c].copy_(self._sample("q", q))
        self.qd_next[c].copy_(self._sample("qd", qd))
        self.tau_next[c].copy_(self._sample("tau", tau))
        sample_ok = bool(torch.isfinite(self.x_next[c]).all())
        self.qd_now[c].copy_(self.qd_next[c])
        qd_ok = sample_ok or bool(torch.isfinite(self.qd_now[c]).all())
        return self.advance(sample_ok, qd_ok)


class ResidualStepProgram:
    """One sample at a time for a generator without a folded step (the model-based ones): its
    `ResidualStream` gives the residual (numpy), `HeadStep` scores V = [residual, θ̇] as `detect`
    does. Same state layout and attributes as `StepProgram`, for `Monitor`."""

    NOT_ASSESSED = NOT_ASSESSED
    PARITY, PREVIOUS_OK, STARTED, SAMPLES, UNASSESSED = StepProgram.PARITY, StepProgram.PREVIOUS_OK, \
        StepProgram.STARTED, StepProgram.SAMPLES, StepProgram.UNASSESSED

    def __init__(self, stream: ResidualStream, fm: FeatureMap, head: Head, spec: DetectorSpec) -> None:
        self.stream = stream
        self.dof, self.joints, self.robot = spec.dof, list(spec.joints), spec.robot
        self.n_consecutive, self.threshold = spec.n_consecutive, spec.threshold
        n, K = len(self.joints), head.offset.shape[0]
        self.v = np.ones(2 * n + 1)  # [residual, θ̇, 1]
        self.residual, self.qd_now = self.v[:n], self.v[n:2 * n]
        self.unknown_threshold, self.residual_gate, self.needs_novelty, self.run_lengths = rule_state(spec, K)
        self.scores = torch.full((K,), math.nan, dtype=DTYPE)
        self.novelty = torch.full((n,), math.nan, dtype=DTYPE)
        self.head = HeadStep(head, self.scores.numpy())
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
                                 novelty, self.unknown_threshold, self.residual_gate)
        self.state[self.UNASSESSED] += 1
        self.scores.fill_(math.nan)
        self.novelty.fill_(math.nan)
        return self.NOT_ASSESSED
