"""`Fleet`: one detector stepping many arms at once, each with its own state, for a central server.

`step(q, qd, tau)` takes one sample of every arm, `(B, dof)` arrays (numpy or torch, row b the
arm `ids[b]`), and returns `(B,)` int64 codes with the meaning of `Monitor.step`: 0 none, k =
`alarm_names[k−1]`, −1 `NOT_ASSESSED`; an arm's first step (after joining or a reset) gives 0.
Arm by arm the codes are those of B separate `Monitor`s, non-finite samples included (an arm whose
pattern is not assessed keeps its run lengths), and the scores agree to rounding (the batched
kernels against the one-state ones).

Arms have stable integer ids, given in increasing order by `add` and never reused; the rows of the
inputs and outputs follow `ids`: arms keep their order, a joined arm comes last, a removed arm's
row and state are gone.

Cost: one batched pass per step over all arms, where B Monitors pay Python and op overhead B
times: the pattern vectors (the MLP's folded hidden layers, the model-based generators' batched
dynamics on the compiled kernels, the momentum observer's recurrence on (B, dof) state), then
`batch_scores` (the folded RBFN of `fdi.detect.folded`) and the rule's recurrence of
`fdi.detect.rule` on the run lengths.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
import torch

from fdi.detect.folded import DTYPE, batch_scores, fold_rbfn
from fdi.detect.rule import NOT_ASSESSED, choose_alarm, evident_scores, step_run_lengths
from fdi.residuals import MLPResidual, MomentumResidual, ResidualGenerator, columns
from fdi.residuals.mlp_residual import HiddenLayers
from fdi.residuals.physics import zero_nonfinite
from fdi.checks import as_tensor, integer

if TYPE_CHECKING:
    from fdi.detect.detector import Detector


def rows_finite(x: torch.Tensor) -> torch.Tensor:
    """`(B,)` bool: the rows of x `(B, d)` float64 that hold no NaN or ±inf, as one matrix-vector
    product (x − x is 0 where finite and NaN elsewhere; a NaN makes its row's sum NaN): torch's bool
    reduction along a short last dimension costs several times more (docs/benchmarks.md)."""
    return torch.mv(x - x, torch.ones(x.shape[-1], dtype=x.dtype)) == 0


class ArmRows:
    """Per-arm state: tensors whose leading dimension is the arm, each refilled with its fresh value
    when an arm joins or is reset."""

    def __init__(self, arms: int, **fields: tuple[tuple[int, ...], torch.dtype, float]) -> None:
        self._fields = fields
        for name, (shape, dtype, fresh) in fields.items():
            setattr(self, name, torch.full((arms, *shape), fresh, dtype=dtype))

    def add(self, n: int) -> None:
        for name, (shape, dtype, fresh) in self._fields.items():
            setattr(self, name, torch.cat([getattr(self, name), torch.full((n, *shape), fresh, dtype=dtype)]))

    def keep(self, rows: torch.Tensor) -> None:
        for name in self._fields:
            setattr(self, name, getattr(self, name)[rows])

    def reset(self, rows: torch.Tensor) -> None:
        for name, (_, _, fresh) in self._fields.items():
            getattr(self, name)[rows] = fresh


class MLPPatterns:
    """The paper's MLP generator's pattern vectors V = [h, x(t−1), θ̇(t)] (`MLPResidual.pattern_vectors`),
    each arm's previous x = (θ, θ̇, τ) of the monitored joints kept: h of the folded hidden layers."""

    def __init__(self, joints: list[int], hidden: HiddenLayers, arms: int) -> None:
        self.hidden, self.joints, self.n = hidden, columns(joints), len(joints)
        self.state = ArmRows(arms, x=((3 * self.n,), DTYPE, math.nan), x_ok=((), torch.bool, False))

    def vectors(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """V `(B, d)` of the patterns ending at this sample, and whether each is assessable `(B,)`."""
        s, J, n = self.state, self.joints, self.n
        x = torch.cat([q[:, J], qd[:, J], tau[:, J]], -1)
        qd_now = x[:, n:2 * n]
        V = torch.cat([self.hidden(s.x), s.x, qd_now], -1)
        ok = s.x_ok & rows_finite(qd_now)
        s.x, s.x_ok = x, rows_finite(x)
        return V, ok


class WindowPatterns:
    """Pattern vectors of a generator without state across samples (model, hybrid): its
    `pattern_vectors` on the window of each arm's previous and current sample."""

    def __init__(self, generator: ResidualGenerator, arms: int, dof: int) -> None:
        self.generator = generator
        self.state = ArmRows(arms, q=((dof,), DTYPE, math.nan), qd=((dof,), DTYPE, math.nan),
                             tau=((dof,), DTYPE, math.nan))

    def vectors(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """V `(B, d)` of the patterns ending at this sample, and whether each is assessable `(B,)`."""
        s = self.state
        window = [torch.stack([last, now], 1) for last, now in ((s.q, q), (s.qd, qd), (s.tau, tau))]
        s.q, s.qd, s.tau = q, qd, tau
        with torch.no_grad():
            V, ok = self.generator.pattern_vectors(*window)
        return V, ok[:, 0]


class MomentumPatterns:
    """The momentum observer's recurrence (`MomentumStream`) on (B, dof) state: r, and p, β of the
    previous sample; p = M(q)q̇ and β = τ + Cᵀq̇ − g − τ_f by the robot's batched compiled kernels,
    friction as the observer models it; the friction band at the pattern speed min(|q̇(i)|, |q̇(i+1)|)."""

    def __init__(self, observer: MomentumResidual, arms: int) -> None:
        self.observer, self.model = observer, observer.model
        self.joints, self.dt, self.decay = columns(observer.joints), observer.dt, observer.decay
        dof, n = observer.model.dof, observer.n_joints
        self.state = ArmRows(arms, r=((dof,), DTYPE, 0.0), p=((dof,), DTYPE, 0.0), beta=((dof,), DTYPE, 0.0),
                             last_ok=((), torch.bool, False), speed=((n,), DTYPE, 0.0))

    def terms(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """p and β `(B, dof)` of finite states and torques (Cᵀq̇ by the compiled kernel, where
        `MomentumResidual.terms` differentiates the kinetic energy)."""
        model = self.model
        p = torch.bmm(model.mass_matrix(q), qd.unsqueeze(-1)).squeeze(-1)
        return p, tau + model.coriolis_transpose(q, qd) - model.gravity(q) - self.observer.friction(qd)

    def vectors(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """V = [r, θ̇] `(B, 2n)` of the patterns ending at this sample, and whether each is assessed."""
        s, J = self.state, self.joints
        finite, tau_ok = rows_finite(q) & rows_finite(qd), rows_finite(tau)
        p, beta = self.terms(zero_nonfinite(q, finite), zero_nonfinite(qd, finite), zero_nonfinite(tau, tau_ok))
        ok = (s.last_ok & finite).unsqueeze(-1)
        drive = (p - s.p) / self.dt - s.beta
        s.r = torch.where(ok, self.decay * s.r + (1 - self.decay) * drive, 0.0)
        s.p, s.beta, s.last_ok = p, beta, finite & tau_ok
        r = torch.where(ok, s.r[:, J], math.nan)
        band = self.observer.friction_band
        if band is not None:
            speed, s.speed = s.speed, qd[:, J].abs()
            r = band.apply(r, torch.minimum(speed, s.speed))
        return torch.cat([r, qd[:, J]], -1), ok.squeeze(-1)


class Fleet:
    """Streaming form of a `Detector` for many arms (a snapshot of its weights when
    `Detector.fleet()` ran); see the module docstring."""

    NOT_ASSESSED = NOT_ASSESSED

    def __init__(self, detector: "Detector", arms: int = 0) -> None:
        arms = integer("arms", arms, at_least=0)
        spec = detector.spec
        self.dof, self.faults, self.alarm_names = spec.dof, tuple(spec.faults), tuple(spec.alarm_names)
        self.n_consecutive, self.threshold = spec.n_consecutive, spec.threshold
        self.unknown_threshold, self.residual_gate = spec.unknown_threshold, spec.residual_gate
        self.unknown_consecutive = spec.unknown_consecutive
        self._needs_novelty = self.unknown_threshold is not None or self.residual_gate is not None
        # copies: the folded constants may be views of the modules' tensors, which later training changes
        generator = copy.deepcopy(detector.residual).eval()
        self._fm = generator.feature_map(detector.feature_scale)
        self._head = fold_rbfn(self._fm, copy.deepcopy(detector.rbfn))
        self._n = len(spec.joints)
        if isinstance(generator, MLPResidual):
            self._patterns = MLPPatterns(generator.joints, generator.hidden_layers(), arms)
        elif isinstance(generator, MomentumResidual):
            self._patterns = MomentumPatterns(generator, arms)
        else:
            self._patterns = WindowPatterns(generator, arms, self.dof)
        K = len(self.faults)
        outputs = K + (self._n if self.unknown_threshold is not None else 0)
        self._state = ArmRows(arms, started=((), torch.bool, False), run_lengths=((outputs,), torch.long, 0),
                              scores=((K,), DTYPE, math.nan))
        self._ids = np.arange(arms, dtype=np.int64)
        self._next_id = arms

    # ----------------------------------------------------------------------------- arms
    @property
    def ids(self) -> list[int]:
        """The arms' ids in row order: row b of `step`'s inputs and outputs is arm ids[b]."""
        return self._ids.tolist()

    def __len__(self) -> int:
        return len(self._ids)

    def add(self, n: int = 1) -> list[int]:
        """Join n fresh arms (rows appended after the current ones); returns their new ids."""
        n = integer("n", n, at_least=0)
        new = np.arange(self._next_id, self._next_id + n, dtype=np.int64)
        self._next_id += n
        self._ids = np.concatenate([self._ids, new])
        for rows in self._rows:
            rows.add(n)
        return new.tolist()

    def remove(self, ids: Iterable[int]) -> None:
        """Let the arms `ids` leave: their rows and state are dropped, the others keep their order."""
        keep = torch.ones(len(self._ids), dtype=torch.bool)
        keep[self._index(ids)] = False
        self._ids = self._ids[keep.numpy()]
        for rows in self._rows:
            rows.keep(keep)

    def reset(self, ids: Iterable[int] | None = None) -> None:
        """Forget the samples and run lengths of the arms `ids` (all without): their next step is a
        first step again."""
        index = torch.arange(len(self._ids)) if ids is None else self._index(ids)
        for rows in self._rows:
            rows.reset(index)

    @property
    def _rows(self) -> tuple[ArmRows, ArmRows]:
        return self._state, self._patterns.state

    def _index(self, ids: Iterable[int]) -> torch.Tensor:
        """Rows of the arms `ids`; ValueError naming the ids that are not in the fleet."""
        wanted = np.asarray(list(ids), dtype=np.int64).reshape(-1)
        rows = np.searchsorted(self._ids, wanted)  # ids stay sorted: new ones are larger
        found = rows < len(self._ids)
        found[found] = self._ids[rows[found]] == wanted[found]
        if not found.all():
            raise ValueError(f"arm ids {wanted[~found].tolist()} are not in the fleet (ids {self.ids})")
        return torch.from_numpy(rows)

    # ----------------------------------------------------------------------------- streaming
    def step(self, q: object, qd: object, tau: object) -> np.ndarray:
        """Decide on one sample of every arm, rows in the order of `ids` (tau held over the interval
        that follows); returns the codes `(B,)` int64."""
        q, qd, tau = self._samples("q", q), self._samples("qd", qd), self._samples("tau", tau)
        if not len(self._ids):  # spares the generators an empty batch
            return np.zeros(0, dtype=np.int64)
        s = self._state
        V, ok = self._patterns.vectors(q, qd, tau)
        scores = batch_scores(self._head, V)
        novelty = torch.addmm(self._fm.m0[:self._n], V, self._fm.M[:self._n].T).abs_() if self._needs_novelty \
            else None
        assessed = s.started & ok & rows_finite(scores)
        codes = torch.where(assessed, self._decide(scores, novelty, assessed), NOT_ASSESSED)
        codes = torch.where(s.started, codes, 0)
        s.scores = torch.where(assessed.unsqueeze(-1), scores, math.nan)
        s.started = torch.ones_like(s.started)
        return codes.numpy()

    def _decide(self, scores: torch.Tensor, novelty: torch.Tensor | None, assessed: torch.Tensor) -> torch.Tensor:
        """The rule's recurrence on the assessed arms' run lengths; the alarm codes `(B,)` (those of
        arms not assessed are meaningless); novelty: None without the unknown-fault rule and the gate."""
        s, K, N = self._state, scores.shape[-1], self.n_consecutive
        runs = step_run_lengths(s.run_lengths[:, :K], evident_scores(scores, novelty, self.residual_gate),
                                self.threshold)
        alarms = choose_alarm(runs, scores, N)
        if self.unknown_threshold is not None:
            unknown = step_run_lengths(s.run_lengths[:, K:], novelty, self.unknown_threshold)
            runs = torch.cat([runs, unknown], -1)
            novel = choose_alarm(unknown, novelty, self.unknown_consecutive)
            alarms = torch.where((alarms == 0) & (novel > 0), novel + K, alarms)
        s.run_lengths = torch.where(assessed.unsqueeze(-1), runs, s.run_lengths)
        return alarms

    def _samples(self, name: str, x: object) -> torch.Tensor:
        t = as_tensor(name, x).detach()
        if tuple(t.shape) != (len(self._ids), self.dof):
            raise ValueError(f"{name}: expected shape ({len(self._ids)}, {self.dof}) (one sample of all "
                             f"{self.dof} joints for each of the fleet's {len(self._ids)} arms, rows in the "
                             f"order of ids), got {tuple(t.shape)}")
        return t.to("cpu", DTYPE)

    @property
    def scores(self) -> torch.Tensor:
        """RBFN outputs of each arm's last step `(B, n_faults)` (NaN where not assessed)."""
        return self._state.scores

    @property
    def run_lengths(self) -> torch.Tensor:
        """Each arm's current run lengths `(B, outputs)`: the outputs', then, with the unknown-fault
        rule, the monitored joints' (as `Monitor.run_lengths`)."""
        return self._state.run_lengths

    def __repr__(self) -> str:
        return f"Fleet(arms={len(self)}, dof={self.dof}, faults={list(self.faults)})"
