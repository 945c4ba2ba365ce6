"""Thresholds from fault-free data: the decision threshold, and the unknown-fault rule's, that keep
a target share of (validation) runs free of false alarms in their fault-free time (all of a
fault-free run, a faulty run's samples before its fault's onset).

Under the N-consecutive rule a run raises an alarm at threshold θ if and only if some output stays
above θ for N consecutive assessed patterns, that is if θ is below the run's *sustained level*
max over outputs k and windows w of N patterns of min over w of output k. Over R runs,
the threshold that lets at most ⌊rate·R⌋ of them alarm is therefore their sustained levels' value
of rank ⌊rate·R⌋ + 1 from the top (the rule is strict: a run whose level equals θ does not alarm).
The unknown-fault threshold is the same statistic of the novelty (|residual inputs|), over the
rule's M consecutive patterns, over the runs the decision threshold leaves alarm-free, with what
remains of the ⌊rate·R⌋ (so that the two rules together stay within it), times a margin, so that
a model mismatch or noise a little larger than the validation runs' is not taken for a fault.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch

from fdi.checks import finite_number, integer

THRESHOLD_MAX = 1.0 - 1e-9  # the rule needs a threshold below 1


def sustained_levels(values: torch.Tensor, n_consecutive: int) -> torch.Tensor:
    """Per run `(R,)`: the largest level some output of `values` `(R, T, K)` exceeds or equals over
    N consecutive assessed patterns (rows with a NaN are skipped, as the rule skips them); −inf
    for a run with fewer than N assessed patterns."""
    integer("n_consecutive", n_consecutive, at_least=1)
    if values.dim() != 3:
        raise ValueError(f"values: expected (runs, patterns, outputs), got shape {tuple(values.shape)}")
    levels = []
    for run in values:
        v = run[torch.isfinite(run).all(-1)]
        levels.append(v.unfold(0, n_consecutive, 1).amin(-1).max() if len(v) >= n_consecutive
                      else torch.tensor(-math.inf, dtype=values.dtype))
    return torch.stack(levels) if levels else values.new_empty(0)


def allowed_level(levels: torch.Tensor, allowed: int) -> float:
    """The smallest threshold under which at most `allowed` of the runs of `levels` alarm (−inf
    when all may)."""
    if allowed >= len(levels):
        return -math.inf
    return float(levels.sort(descending=True).values[allowed])


@dataclass(frozen=True)
class Calibration:
    """threshold: the decision threshold chosen; unknown_threshold: the unknown-fault rule's (None
    without it); score_level, novelty_level: the runs' sustained levels at the target
    rank; runs: runs used; met: False when no threshold below 1 meets the target."""

    threshold: float
    unknown_threshold: float | None
    score_level: float
    novelty_level: float | None
    runs: int
    false_alarm_rate: float
    met: bool

    def as_dict(self) -> dict:
        return asdict(self)


def check_calibration(false_alarm_rate: float, unknown_margin: float | None) -> tuple[float, float | None]:
    """The calibration's options as floats; ValueError for a rate outside [0, 1) or a margin <= 0."""
    rate = finite_number("false_alarm_rate", false_alarm_rate)
    if not 0.0 <= rate < 1.0:
        raise ValueError(f"false_alarm_rate must lie in [0, 1), got {false_alarm_rate!r}")
    margin = None if unknown_margin is None else finite_number("unknown_margin", unknown_margin, above=0.0)
    return rate, margin


def calibrate(scores: torch.Tensor, novelty: torch.Tensor, n_consecutive: int, *, false_alarm_rate: float,
              floor: float, unknown_margin: float | None, unknown_consecutive: int | None = None) -> Calibration:
    """Thresholds from the scores `(R, T, K)` and novelty `(R, T, n)` of R runs, NaN where not
    fault-free (not assessed, or a fault acts): the
    decision threshold is the allowed sustained level of the scores, but at least `floor`; the
    unknown threshold (if `unknown_margin` is given) `unknown_margin` × the allowed sustained level
    of the novelty over `unknown_consecutive` patterns (default `n_consecutive`)."""
    if scores.dim() != 3 or not len(scores):
        raise ValueError(f"calibration needs fault-free runs: scores of shape (runs, patterns, outputs), "
                         f"got {tuple(scores.shape)}")
    rate, margin = check_calibration(false_alarm_rate, unknown_margin)
    allowed = int(math.floor(rate * len(scores) + 1e-9))
    score_levels = sustained_levels(scores, n_consecutive)
    level = allowed_level(score_levels, allowed)
    threshold = min(max(float(floor), level), THRESHOLD_MAX)
    novelty_level = unknown = None
    if margin is not None:
        quiet = score_levels <= threshold  # the runs the decision threshold leaves alarm-free
        # an unmet target (more loud runs than allowed) leaves the unknown rule no alarm to spend;
        # with no quiet run at all, its threshold comes from every run
        novelty_level = allowed_level(sustained_levels(novelty[quiet] if quiet.any() else novelty,
                                                       unknown_consecutive or n_consecutive),
                                      max(0, allowed - int((~quiet).sum())))
        unknown = margin * novelty_level if novelty_level > 0 else None
    return Calibration(threshold=threshold, unknown_threshold=unknown, score_level=level,
                       novelty_level=novelty_level, runs=len(scores), false_alarm_rate=rate,
                       met=level < THRESHOLD_MAX)
