"""Patterns for the two networks, cut from simulated `Runs`, as LightningDataModules.

MLP patterns (fault-free): x = (θ(t), θ̇(t), τ(t)) of the monitored joints, target θ̇(t+Δt).
RBFN patterns: the `Detector`'s features [residual, θ̇] at t+Δt, target one output per fault class,
1 while that fault acts over the interval, else 0; `labels` keep the class (0 = fault-free).
Patterns with a non-finite value (a dropped sample, recorded as NaN; the samples the residual does
not assess) are left out of both, as the detectors leave them out.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import lightning as L
import torch
from torch.utils.data import DataLoader, TensorDataset

from fdi.sim.runs import Runs


def mlp_patterns(runs: Runs, joints: Sequence[int], dtype: torch.dtype = torch.float32,
                 name: str = "runs") -> tuple[torch.Tensor, torch.Tensor]:
    """(x (N, 3j), θ̇(t+Δt) (N, j)) from fault-free runs, the N <= B·T finite patterns; raises if a
    fault is active anywhere."""
    if bool((runs.labels != 0).any()):
        b, t = (int(i) for i in (runs.labels != 0).nonzero()[0])
        raise ValueError(f"{name}: MLP patterns must be fault-free, but run {b} has fault "
                         f"{runs.fault_names[int(runs.labels[b, t])]!r} at interval {t}")
    J = list(joints)
    x = torch.cat([runs.q[:, :-1, J], runs.qd[:, :-1, J], runs.tau[:, :, J]], -1).reshape(-1, 3 * len(J))
    y = runs.qd[:, 1:, J].reshape(-1, len(J))
    kept = torch.isfinite(x).all(-1) & torch.isfinite(y).all(-1)
    if int(kept.sum()) < 2:
        raise ValueError(f"{name}: {int(kept.sum())} finite pattern(s) of {len(kept)}; the MLP needs at least 2 (its "
                         "input standardisation needs a spread): give more runs or samples")
    return x[kept].to(dtype), y[kept].to(dtype)


def draws_with_replacement(n: int, count: int, generator: torch.Generator) -> torch.Tensor:
    """`count` indices in [0, n), drawn as torch's `RandomSampler(replacement=True)` draws them (32 at
    a time from `generator`), so that the batches are those of a DataLoader over that sampler."""
    chunks = [torch.randint(high=n, size=(32,), dtype=torch.int64, generator=generator) for _ in range(count // 32)]
    chunks.append(torch.randint(high=n, size=(count % 32,), dtype=torch.int64, generator=generator))
    return torch.cat(chunks)


class Batches:
    """Mini-batches `(x[i], y[i])` of given index rows `(steps, batch)`: one gather per step, where a
    DataLoader indexes and collates each pattern (docs/benchmarks.md, "Main job", has what it saved)."""

    def __init__(self, x: torch.Tensor, y: torch.Tensor, rows: torch.Tensor) -> None:
        self.x, self.y, self.rows = x, y, rows

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        for i in self.rows:
            yield self.x[i], self.y[i]


def one_hot_targets(labels: torch.Tensor, n_faults: int) -> torch.Tensor:
    """(N, n_faults) float64 targets: column k−1 is 1 where the label is k."""
    return torch.nn.functional.one_hot(labels, n_faults + 1)[:, 1:].double()


class MLPDataModule(L.LightningDataModule):
    """Fault-free training patterns for `ResidualMLP`, with an optional validation set.

    One training epoch is `steps` random mini-batches (drawn with replacement), so that a run of
    many steps on a few hundred patterns is one epoch with one progress bar, not thousands; they are
    the batches a DataLoader with `RandomSampler(replacement=True)` would give, gathered directly.
    `target`, if given, replaces θ̇(t+Δt) as what the network regresses: a function of the runs
    giving `(B, T−1, j)` per pattern (e.g. what a nominal model mispredicts, for a hybrid residual).
    """

    def __init__(self, train: Runs, joints: Sequence[int], val: Runs | None = None, batch_size: int = 64,
                 steps: int = 1000, seed: int = 0, target: Callable[[Runs], torch.Tensor] | None = None) -> None:
        super().__init__()
        self.x, self.y = self._patterns(train, joints, target, "MLP training runs")
        self.val = self._patterns(val, joints, target, "MLP validation runs") if val is not None else None
        self.batch_size, self.steps, self.seed = min(batch_size, len(self.x)), steps, seed

    @staticmethod
    def _patterns(runs: Runs, joints: Sequence[int], target: Callable[[Runs], torch.Tensor] | None,
                  name: str) -> tuple[torch.Tensor, torch.Tensor]:
        x, y = mlp_patterns(runs, joints, name=name)
        return (x, y) if target is None else (x, target(runs).reshape(y.shape).to(y.dtype))

    def train_dataloader(self) -> Batches:
        generator = torch.Generator().manual_seed(self.seed)
        rows = draws_with_replacement(len(self.x), self.steps * self.batch_size, generator)
        return Batches(self.x, self.y, rows.view(self.steps, self.batch_size))

    def val_dataloader(self) -> DataLoader | list:
        if self.val is None:
            return []
        return DataLoader(TensorDataset(*self.val), batch_size=4096)


class RBFDataModule(L.LightningDataModule):
    """Classifier patterns from training and test runs, given the residual feature map."""

    def __init__(self, features: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor],
                 train: Runs, test: Runs, n_faults: int) -> None:
        super().__init__()
        self.n_faults = n_faults
        self.train_set = self.patterns(features, train, "RBFN training runs")
        self.test_set = self.patterns(features, test, "RBFN test runs")

    def patterns(self, features: Callable, runs: Runs, name: str) -> TensorDataset:
        x = features(runs.q, runs.qd, runs.tau)
        x, labels = x.reshape(-1, x.shape[-1]), runs.labels.reshape(-1)
        kept = torch.isfinite(x).all(-1)
        x, labels = x[kept], labels[kept]
        missing = sorted(set(range(self.n_faults + 1)) - set(labels.unique().tolist()))
        if missing:
            names = [runs.fault_names[k] for k in missing]
            raise ValueError(f"{name}: no pattern of class(es) {names}; every fault class and the "
                             "fault-free class need patterns")
        return TensorDataset(x, one_hot_targets(labels, self.n_faults), labels)

    def train_dataloader(self) -> DataLoader:
        return DataLoader(self.train_set, batch_size=len(self.train_set))

    def test_dataloader(self) -> list[DataLoader]:
        """The training and the test patterns, in this order (RBFClassifier eval_sets)."""
        return [DataLoader(d, batch_size=len(d)) for d in (self.train_set, self.test_set)]
