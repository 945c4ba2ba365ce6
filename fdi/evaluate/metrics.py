"""Run-level FDI metrics: false alarms, missed and mis-isolated faults, detection delay, confusion.

A *run* is one test trajectory under one fault condition (or none), with per-sample labels
(0 = no fault active, k = fault k active) and the alarms of `fdi.detect.rule.decide`. Definitions:

- false alarm: the run has a declaration *onset* (alarm changes to a non-zero class) at a sample
  where no fault is active; a declaration that began during a fault and outlasts it is not one.
- detected: some sample has the alarm equal to the active fault's class while it is active;
  missed: a faulty run that is not detected.
- mis-isolated: a faulty run with a declaration of another fault class while the fault is active.
- delay: samples from the fault's first active sample to its first correct declaration (detected
  runs only; the N-consecutive rule makes N-1 the smallest possible delay).
- confusion[i, j]: runs whose true class is i (0 = fault-free) and whose first declaration (during
  the fault for faulty runs, anywhere for fault-free runs) is j (0 = none).

Rates are over all test runs, as in Terra & Tinós (their Table 6: 4 of 120 runs = 3.33 %).

`operation_metrics` adds what matters on long runs of ordinary operation (the realistic scenario):
false alarms per hour, delay percentiles, isolation per class, ROC AUC, and detection of faults
outside the catalogue; faulty runs whose fault does not change the motion are left out of it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch


@dataclass(frozen=True)
class RunMetrics:
    test_runs: int
    faulty_runs: int
    false_alarms: int
    false_alarm_rate: float
    missed: int
    missed_rate: float
    misisolated: int
    misisolated_rate: float
    mean_delay_samples: float | None
    delays: list[int]
    confusion: list[list[int]]

    def as_dict(self) -> dict:
        return asdict(self)


def run_metrics(alarms: torch.Tensor, labels: torch.Tensor, n_faults: int, n_alarms: int | None = None) -> RunMetrics:
    """Metrics over runs from alarms and labels, both `(R, T)` integer tensors; labels in
    0..n_faults, alarms in 0..n_alarms (default n_faults; more for a detector's unknown-fault
    declarations, which count as declarations of another class: `confusion` has n_alarms + 1
    columns)."""
    if alarms.shape != labels.shape or alarms.dim() != 2:
        raise ValueError(f"alarms and labels must both be (runs, samples); got {tuple(alarms.shape)} "
                         f"and {tuple(labels.shape)}")
    n_alarms = n_faults if n_alarms is None else n_alarms
    for name, x, top in (("alarms", alarms, n_alarms), ("labels", labels, n_faults)):
        if x.numel() and (x.min() < 0 or x.max() > top):
            raise ValueError(f"{name} must lie in 0..{top}, found {int(x.min())}..{int(x.max())}")
    previous = torch.nn.functional.pad(alarms[:, :-1], (1, 0))
    onset = (alarms != 0) & (alarms != previous)
    false_alarm = (onset & (labels == 0)).any(1)

    true_class = labels.max(1).values
    mixed = ((labels != 0) & (labels != true_class.unsqueeze(1))).any(1)
    if bool(mixed.any()):
        run = int(mixed.nonzero()[0])
        raise ValueError(f"run {run} has more than one fault class in its labels; one per run")
    faulty = true_class > 0
    active = labels != 0
    correct = active & (alarms == labels)
    detected = correct.any(1)
    wrong = active & (alarms != 0) & (alarms != labels)
    t = torch.arange(labels.shape[1])

    delays = []
    confusion = torch.zeros(n_faults + 1, n_alarms + 1, dtype=torch.long)
    for r in range(labels.shape[0]):
        window = active[r] if faulty[r] else torch.ones_like(active[r])
        declared = alarms[r][window & (alarms[r] != 0)]
        confusion[true_class[r], declared[0] if declared.numel() else 0] += 1
        if detected[r]:
            delays.append(int(t[correct[r]][0] - t[active[r]][0]))

    runs = labels.shape[0]
    rate = (lambda n: n / runs) if runs else (lambda n: 0.0)
    false_alarms = int(false_alarm.sum())
    missed = int((faulty & ~detected).sum())
    misisolated = int((faulty & wrong.any(1)).sum())
    return RunMetrics(
        test_runs=runs, faulty_runs=int(faulty.sum()),
        false_alarms=false_alarms, false_alarm_rate=rate(false_alarms),
        missed=missed, missed_rate=rate(missed),
        misisolated=misisolated, misisolated_rate=rate(misisolated),
        mean_delay_samples=sum(delays) / len(delays) if delays else None,
        delays=delays, confusion=confusion.tolist())


@dataclass(frozen=True)
class OperationMetrics:
    """See `operation_metrics`. Delays in samples and in milliseconds; rates None without runs."""

    runs: int
    false_alarm_runs: int
    false_alarm_rate: float | None
    fault_free_hours: float
    false_alarm_events: int
    false_alarms_per_hour: float | None
    delay_median_samples: float | None
    delay_p95_samples: float | None
    delay_median_ms: float | None
    delay_p95_ms: float | None
    unchanged_runs: int
    catalogue_runs: int
    missed_any: int
    missed_any_rate: float | None
    misisolated: int
    misisolated_rate: float | None
    first_right: int
    first_right_rate: float | None
    isolation_accuracy: list[float | None]
    unknown_runs: int
    unknown_detected: int
    unknown_detection_rate: float | None
    auc: float | None
    delay_from_evidence_median_samples: float | None = None

    def as_dict(self) -> dict:
        return asdict(self)


def operation_metrics(alarms: torch.Tensor, labels: torch.Tensor, dt: float, *, n_catalogue: int,
                      scores: torch.Tensor | None = None, changed: torch.Tensor | None = None,
                      evident: torch.Tensor | None = None) -> OperationMetrics:
    """Metrics of long runs from alarms and labels, both `(R, T)` integer tensors.

    Labels 1..n_catalogue are faults of the detector's catalogue, larger ones faults outside it
    (`fdi.sim.Runs.n_catalogue`); alarms are 0 (none), a catalogue class, or any other positive code
    (e.g. an "unknown fault" declaration). dt: sample period (s). scores: `(R, T)` or `(R, T, K)`
    fault scores per pattern (the largest of the K outputs is the fault score; NaN not assessed).
    changed: `(R,)` bool, the faulty runs whose fault changes the motion at all
    (`fdi.sim.Runs.changes_motion()`); default all faulty runs. evident: `(R, T)` labels that begin
    where each fault has changed the motion (`fdi.sim.Runs.evident_labels`). Definitions:

    - fault-free time: the intervals before each run's fault onset (all of a fault-free run), × dt;
      false_alarm_events: declaration onsets (see `run_metrics`) in it; per hour of it;
      false_alarm_runs: runs with at least one, over all runs (false_alarm_rate).
    - catalogue_runs: runs of a catalogue class whose fault changes the motion; missed_any: those
      with no declaration of any fault while it acts (a wrong class is a misisolation, not a miss).
    - delay: from the fault's first active sample to its first correct declaration, catalogue runs;
      median and p95 linearly interpolated (numpy's default percentile). With `evident`, the median
      of the same declarations from the first evident sample instead (negative when declared before
      the motion changed): how much of the delay the detector takes, and how much the fault's
      wait before it shows.
    - isolation: the first declaration of a catalogue class while the fault acts (an unknown-fault
      declaration before it neither isolates nor misisolates); isolation_accuracy[k − 1]: catalogue
      runs of class k where it is k, over the catalogue runs of class k (None without any);
      misisolated: catalogue runs where it is another class, over the catalogue runs;
      first_right: catalogue runs whose first declaration of any alarm (an unknown-fault one
      included) while the fault acts names their class, over the catalogue runs.
    - unknown_detection_rate: runs of a class outside the catalogue, fault changing the motion,
      with a declaration of any fault while it acts.
    - auc: ROC AUC of the fault score, fault-free-time patterns against patterns where a fault that
      changes the motion acts (`roc_auc`); None without scores or without one of the two.
    - unchanged_runs: faulty runs left out because their fault does not change the motion.
    """
    if alarms.shape != labels.shape or alarms.dim() != 2:
        raise ValueError(f"alarms and labels must both be (runs, samples); got {tuple(alarms.shape)} "
                         f"and {tuple(labels.shape)}")
    for name, x in (("alarms", alarms), ("labels", labels)):
        if x.numel() and int(x.min()) < 0:
            raise ValueError(f"{name} must be >= 0 (0 = none), found {int(x.min())}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a sample period > 0 s, got {dt!r}")
    if not isinstance(n_catalogue, int) or n_catalogue < 0:
        raise ValueError(f"n_catalogue: expected a number of classes >= 0, got {n_catalogue!r}")
    R, T = labels.shape
    true_class = labels.max(1).values if T else torch.zeros(R, dtype=torch.long)
    if bool(((labels != 0) & (labels != true_class[:, None])).any()):
        raise ValueError(f"run {int(((labels != 0) & (labels != true_class[:, None])).any(1).nonzero()[0])} has "
                         "more than one fault class in its labels; one per run")
    faulty = true_class > 0
    if changed is None:
        changed = faulty
    elif changed.shape != (R,) or changed.dtype != torch.bool:
        raise ValueError(f"changed: expected a ({R},) bool tensor, got {tuple(changed.shape)} {changed.dtype}")
    changed = changed & faulty
    if evident is not None and evident.shape != labels.shape:
        raise ValueError(f"evident: expected shape {tuple(labels.shape)} as the labels, got {tuple(evident.shape)}")
    active = labels != 0
    t = torch.arange(T)
    onset = torch.where(active.any(1), active.int().argmax(1), T)
    fault_free = t < onset[:, None]
    previous = torch.nn.functional.pad(alarms[:, :-1], (1, 0))
    declaration = (alarms != 0) & (alarms != previous)
    events = int((declaration & fault_free).sum())
    hours = float(fault_free.sum()) * dt / 3600

    catalogue = changed & (true_class <= n_catalogue)
    unknown = changed & (true_class > n_catalogue)
    declared = (active & (alarms != 0)).any(1)
    right = torch.where(active & (alarms == labels), t, T).min(1).values  # the first correct declaration
    named = catalogue & (right < T)
    delays = (right - onset)[named].double()
    from_evidence = None
    if evident is not None:
        shows = torch.where(evident != 0, t, T).min(1).values
        from_evidence = quantile((right - shows)[named & (shows < T)].double(), 0.5)
    isolating = active & (alarms >= 1) & (alarms <= n_catalogue)
    first = torch.where(isolating, t, T).min(1).values
    first_class = alarms.gather(1, first.clamp_max(T - 1)[:, None])[:, 0] if T else true_class
    isolation = []
    for k in range(1, n_catalogue + 1):
        runs_k = catalogue & (true_class == k)
        n = int(runs_k.sum())
        isolation.append(int((runs_k & (first < T) & (first_class == k)).sum()) / n if n else None)
    misisolated = int((catalogue & (first < T) & (first_class != true_class)).sum())
    first_any = torch.where(active & (alarms != 0), t, T).min(1).values
    first_alarm = alarms.gather(1, first_any.clamp_max(T - 1)[:, None])[:, 0] if T else true_class
    first_right = int((catalogue & (first_any < T) & (first_alarm == true_class)).sum())
    false_alarm_runs = int((declaration & fault_free).any(1).sum())

    auc = None
    if scores is not None:
        if scores.shape[:2] != labels.shape or scores.dim() not in (2, 3):
            raise ValueError(f"scores: expected (runs, samples) or (runs, samples, outputs) matching the labels "
                             f"{tuple(labels.shape)}, got {tuple(scores.shape)}")
        score = scores if scores.dim() == 2 else scores.max(-1).values
        assessed = torch.isfinite(score)
        negatives, positives = score[fault_free & assessed], score[active & changed[:, None] & assessed]
        auc = roc_auc(negatives, positives) if len(negatives) and len(positives) else None

    def share(count: int, total: int) -> float | None:
        return count / total if total else None

    median, p95 = quantile(delays, 0.5), quantile(delays, 0.95)
    missed = int((catalogue & ~declared).sum())
    return OperationMetrics(
        runs=R, false_alarm_runs=false_alarm_runs, false_alarm_rate=share(false_alarm_runs, R),
        fault_free_hours=hours, false_alarm_events=events, false_alarms_per_hour=events / hours if hours else None,
        delay_median_samples=median, delay_p95_samples=p95,
        delay_median_ms=None if median is None else median * dt * 1000,
        delay_p95_ms=None if p95 is None else p95 * dt * 1000,
        unchanged_runs=int((faulty & ~changed).sum()), catalogue_runs=int(catalogue.sum()),
        missed_any=missed, missed_any_rate=share(missed, int(catalogue.sum())), misisolated=misisolated,
        misisolated_rate=share(misisolated, int(catalogue.sum())), first_right=first_right,
        first_right_rate=share(first_right, int(catalogue.sum())), isolation_accuracy=isolation,
        unknown_runs=int(unknown.sum()), unknown_detected=int((unknown & declared).sum()),
        unknown_detection_rate=share(int((unknown & declared).sum()), int(unknown.sum())), auc=auc,
        delay_from_evidence_median_samples=from_evidence)


def quantile(x: torch.Tensor, q: float) -> float | None:
    """The q-quantile of x (linearly interpolated, numpy's default); None for an empty x."""
    return float(torch.quantile(x, q)) if len(x) else None


def roc_auc(negatives: torch.Tensor, positives: torch.Tensor) -> float:
    """Area under the ROC curve of scores (higher = more faulty): the Mann-Whitney rank statistic,
    P(positive > negative) + ½·P(tie), with average ranks for ties."""
    if negatives.dim() != 1 or positives.dim() != 1 or not len(negatives) or not len(positives):
        raise ValueError(f"roc_auc: expected two non-empty 1-d score tensors, got shapes "
                         f"{tuple(negatives.shape)} and {tuple(positives.shape)}")
    x = torch.cat([negatives, positives]).to(torch.float64)
    order = x.argsort()
    _, inverse, counts = torch.unique_consecutive(x[order], return_inverse=True, return_counts=True)
    ends = counts.cumsum(0).to(torch.float64)
    ranks = torch.empty_like(x)
    ranks[order] = ((ends - counts + 1 + ends) / 2)[inverse]
    n0, n1 = len(negatives), len(positives)
    return float((ranks[n0:].sum() - n1 * (n1 + 1) / 2) / (n0 * n1))
