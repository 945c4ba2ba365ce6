"""The decision rule: fault k is declared once output k has stayed above a threshold for N samples.

The rule is a recurrence on one run-length counter per output, so the batched form here, the
ONNX export's step (`step_run_lengths` and `choose_alarm` on one pattern, `fdi.detect.export`) and
the one-sample-at-a-time `Monitor` give the same decisions by construction (`step_decision`, the
same recurrence on Python numbers for the Monitor's hot path).
Declarations do not latch: `alarms[t] = k` while output k's current run is at least N long, which
lets metrics tell a declaration's onset from its continuation.

Unknown faults: with an `unknown_threshold`, each monitored joint also has a novelty value per
pattern (its residual input's magnitude, `|residual / feature_scale|`). While no catalogue output
is declared, joint i whose novelty has stayed above the unknown threshold for M patterns
(`unknown_consecutive`, N unless given) is declared an unknown fault at that joint, code
`n_faults + 1 + i` (largest novelty first), so that an RBFN whose outputs are near zero away from
its training data cannot hide a large residual. An M above N gives the RBFN that long to name a
catalogue fault first.

Residual evidence: with a `residual_gate`, a catalogue output counts as above the threshold only
at patterns where some monitored joint's novelty reaches the gate (`evident_scores`): a fault must
show in the residual, so that outputs which rise with the velocities alone, where the RBFN saw no
fault-free data, cannot declare one.

Patterns that could not be assessed (a non-finite input, see `fdi.detect.detector`) are given as
`valid = False`: they leave every run length as it was (neither advance nor reset) and their alarm
is `NOT_ASSESSED` (−1). The N consecutive outputs are thus counted over the assessed patterns.
"""


import math

import torch

from fdi.checks import check_trailing_shape, finite_number, integer

NOT_ASSESSED = -1


def check_rule(n_consecutive: int, threshold: float) -> None:
    """Raise ValueError for a rule that cannot fire or fires on nothing."""
    integer("n_consecutive", n_consecutive, at_least=1)
    if not 0.0 < finite_number("threshold", threshold) < 1.0:
        raise ValueError(f"threshold must lie in (0, 1), got {threshold!r}")


def choose_alarm(run_lengths: torch.Tensor, scores: torch.Tensor, n_consecutive: int) -> torch.Tensor:
    """Alarm code (0 = none, k = output k) from run lengths and scores `(..., K)`.

    Isolation: of the outputs whose run has reached N, the one with the largest score (ties: the
    lowest index).
    """
    ready = run_lengths >= n_consecutive
    masked = torch.where(ready, scores, torch.full_like(scores, -torch.inf))
    return torch.where(ready.any(-1), masked.argmax(-1) + 1, 0)


def step_run_lengths(run_lengths: torch.Tensor, scores: torch.Tensor, threshold: float | torch.Tensor) -> torch.Tensor:
    """One assessed sample of the recurrence: a run grows while its output stays above threshold
    (NaN resets)."""
    return torch.where(scores > threshold, run_lengths + 1, 0)


def _step_outputs(values: list[float], run_lengths: list[int], first: int, n_consecutive: int,
                  threshold: float) -> int:
    """The recurrence on run_lengths[first:first + len(values)]; the (1-based) output declared."""
    alarm = 0
    best = 0.0
    for k in range(len(values)):
        value = values[k]
        run = run_lengths[first + k] + 1 if value > threshold else 0
        run_lengths[first + k] = run
        if run >= n_consecutive and (alarm == 0 or value > best):
            alarm = k + 1
            best = value
    return alarm


def step_decision(scores: list[float], run_lengths: list[int], n_consecutive: int, threshold: float,
                  novelty: list[float], unknown_threshold: float, residual_gate: float = 0.0,
                  unknown_consecutive: int | None = None) -> int:
    """`decide` for one assessed sample on Python numbers, updating `run_lengths` (the K outputs',
    then, with the unknown-fault rule, the monitored joints') in place; returns the alarm code.
    `novelty` is read by the unknown-fault rule (`unknown_threshold` < inf, after
    `unknown_consecutive` patterns, default N) and the residual gate (`residual_gate` > 0), and may
    be empty when both are off."""
    evident = residual_gate <= 0.0 or _reaches(novelty, residual_gate)
    alarm = _step_outputs(scores, run_lengths, 0, n_consecutive, threshold if evident else math.inf)
    if unknown_threshold < math.inf:
        unknown = _step_outputs(novelty, run_lengths, len(scores), unknown_consecutive or n_consecutive,
                                unknown_threshold)
        if alarm == 0 and unknown > 0:
            alarm = len(scores) + unknown
    return alarm


def _reaches(novelty: list[float], residual_gate: float) -> bool:
    """Whether one pattern's novelty reaches the residual gate at some joint."""
    for value in novelty:
        if value >= residual_gate:
            return True
    return False


def _check_novelty(scores: torch.Tensor, novelty: torch.Tensor | None, needed_by: str) -> None:
    if novelty is None or novelty.shape[:-1] != scores.shape[:-1]:
        raise ValueError(f"novelty: expected shape {tuple(scores.shape[:-1])} + (joints,) with {needed_by}, "
                         f"got {None if novelty is None else tuple(novelty.shape)}")


def evident_scores(scores: torch.Tensor, novelty: torch.Tensor,
                   residual_gate: float | torch.Tensor | None) -> torch.Tensor:
    """`scores` `(..., T, K)` with the patterns whose largest novelty `(..., T, n)` is below the
    residual gate set to 0 (below any threshold); NaN patterns stay NaN; as they are without a gate."""
    if residual_gate is None:
        return scores
    _check_novelty(scores, novelty, "a residual_gate")
    quiet = (novelty < residual_gate).all(-1, keepdim=True) & ~torch.isnan(scores)
    return scores.masked_fill(quiet, 0.0)


def run_lengths(above: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
    """Run length `(..., T, K)` of each output above its threshold (`above`, bool) at each pattern,
    counted over the `valid` `(..., T)` patterns (all without it)."""
    t = torch.arange(above.shape[-2], device=above.device).unsqueeze(-1)
    if valid is None:
        # Run length at t = t - (last index <= t where the output was not above threshold).
        return t - torch.where(above, -1, t.expand_as(above)).cummax(dim=-2).values
    assessed = valid.unsqueeze(-1)
    # Run length at t = assessed highs since the last assessed low at or before t.
    highs = (above & assessed).cumsum(dim=-2)
    last_low = torch.where(~above & assessed, t, -1).cummax(dim=-2).values
    return highs - torch.where(last_low >= 0, highs.gather(-2, last_low.clamp_min(0)), 0)


def decide(scores: torch.Tensor, n_consecutive: int, threshold: float = 0.5,
           valid: torch.Tensor | None = None, novelty: torch.Tensor | None = None,
           unknown_threshold: float | None = None, residual_gate: float | None = None,
           unknown_consecutive: int | None = None) -> torch.Tensor:
    """Alarms `(..., T)` int64 from classifier outputs `(..., T, K)` under the N-consecutive rule.

    `valid` `(..., T)` bool marks the assessed patterns; the others get `NOT_ASSESSED` and leave the
    run lengths unchanged. Without it every pattern counts (a NaN output resets its run).
    `novelty` `(..., T, n)` and `unknown_threshold`: the unknown-fault rule (module docstring),
    codes K + 1 .. K + n, after `unknown_consecutive` patterns (default N); `residual_gate` (with
    `novelty`): the residual evidence the catalogue outputs need.
    """
    check_rule(n_consecutive, threshold)
    check_trailing_shape("scores", scores, (None, None))
    if valid is not None and valid.shape != scores.shape[:-1]:
        raise ValueError(f"valid: expected shape {tuple(scores.shape[:-1])} (scores without the "
                         f"output dimension), got {tuple(valid.shape)}")
    alarms = choose_alarm(run_lengths(evident_scores(scores, novelty, residual_gate) > threshold, valid), scores,
                          n_consecutive)
    if unknown_threshold is not None:
        _check_novelty(scores, novelty, "an unknown_threshold")
        unknown = choose_alarm(run_lengths(novelty > unknown_threshold, valid), novelty,
                               unknown_consecutive or n_consecutive)
        alarms = torch.where((alarms == 0) & (unknown > 0), unknown + scores.shape[-1], alarms)
    return alarms if valid is None else torch.where(valid, alarms, NOT_ASSESSED)
