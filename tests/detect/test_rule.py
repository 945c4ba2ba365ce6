import pytest
import torch

from fdi.detect.rule import (NOT_ASSESSED, check_rule, choose_alarm, decide, evident_scores, step_decision,
                             step_run_lengths)


def scores_from(pattern: str, k: int = 2) -> torch.Tensor:
    """'.' = all outputs low, '1'/'2' = that output high, 'b' = both high (output 2 higher)."""
    rows = {".": [0.1, 0.2], "1": [0.9, 0.1], "2": [0.3, 0.8], "b": [0.6, 0.7]}
    return torch.tensor([rows[c][:k] for c in pattern], dtype=torch.float64)


def test_run_of_n_minus_one_does_not_fire_run_of_n_does():
    n = 5
    assert decide(scores_from("." + "1" * 4 + "."), n).tolist() == [0] * 6
    assert decide(scores_from("." + "1" * 5 + "."), n).tolist() == [0, 0, 0, 0, 0, 1, 0]


def test_alarm_holds_while_run_continues_and_isolates_the_class():
    alarms = decide(scores_from("222111.2"), 3).tolist()
    assert alarms == [0, 0, 2, 0, 0, 1, 0, 0]


def test_both_outputs_ready_picks_the_larger_score():
    assert decide(scores_from("bbb"), 3).tolist() == [0, 0, 2]


def test_threshold_is_strict():
    s = torch.full((4, 1), 0.5, dtype=torch.float64)
    assert decide(s, 1).tolist() == [0, 0, 0, 0]
    assert decide(s + 1e-12, 1).tolist() == [1, 1, 1, 1]


def test_nan_score_resets_the_run():
    s = scores_from("11.11")
    s[2, 0] = float("nan")
    s[2, 1] = float("nan")
    assert decide(s, 2).tolist() == [0, 1, 0, 0, 1]


def test_batched_equals_streaming_recurrence():
    g = torch.Generator().manual_seed(0)
    scores = torch.rand(4, 3, 50, 3, generator=g, dtype=torch.float64) * 0.8 + 0.1
    batched = decide(scores, 3)
    runs = torch.zeros(4, 3, 3, dtype=torch.long)
    for t in range(50):
        runs = step_run_lengths(runs, scores[..., t, :], 0.5)
        assert torch.equal(choose_alarm(runs, scores[..., t, :], 3), batched[..., t])


@pytest.mark.parametrize("n, threshold", [(0, 0.5), (2.0, 0.5), (True, 0.5), (3, 1.0), (3, 0.0)])
def test_bad_rule_is_refused(n, threshold):
    with pytest.raises(ValueError, match="n_consecutive|threshold"):
        check_rule(n, threshold)


def test_scores_shape_is_checked():
    with pytest.raises(ValueError, match=r"scores: expected shape \(\.\.\., \*, \*\), got \(5,\)"):
        decide(torch.zeros(5), 2)


def test_not_assessed_patterns_are_skipped_by_the_run_counters():
    g = torch.Generator().manual_seed(1)
    scores = torch.rand(3, 60, 2, generator=g, dtype=torch.float64) * 0.6 + 0.3
    valid = torch.rand(3, 60, generator=g) > 0.25
    alarms = decide(scores, 3, valid=valid)
    for r in range(3):  # reference: the plain rule on the assessed patterns alone, put back in place
        assert alarms[r][valid[r]].tolist() == decide(scores[r][valid[r]], 3).tolist()
        assert (alarms[r][~valid[r]] == NOT_ASSESSED).all()
    assert torch.equal(decide(scores, 3, valid=torch.ones(3, 60, dtype=torch.bool)), decide(scores, 3))
    with pytest.raises(ValueError, match=r"valid: expected shape \(3, 60\)"):
        decide(scores, 3, valid=valid[0])


def test_hand_made_run_across_a_not_assessed_pattern():
    s = scores_from("111111")
    valid = torch.tensor([True, True, False, True, False, True])
    assert decide(s, 3, valid=valid).tolist() == [0, 0, -1, 1, -1, 1]


def test_step_decision_is_the_recurrence_on_python_numbers():
    g = torch.Generator().manual_seed(2)
    scores = torch.rand(200, 3, generator=g, dtype=torch.float64) * 0.8 + 0.1
    scores[50] = torch.tensor([0.9, 0.9, 0.2], dtype=torch.float64)  # a tie: the lowest index wins
    runs_t, runs_py = torch.zeros(3, dtype=torch.long), [0, 0, 0]
    for t in range(200):
        runs_t = step_run_lengths(runs_t, scores[t], 0.5)
        expected = int(choose_alarm(runs_t, scores[t], 2))
        assert step_decision(scores[t].tolist(), runs_py, 2, 0.5, [], float("inf")) == expected
        assert runs_py == runs_t.tolist()


def test_unknown_fault_rule_declares_the_joint_with_the_largest_residual():
    scores = scores_from("......11111")  # the RBFN sees nothing until pattern 6
    novelty = torch.tensor([[0.5, 0.2]] * 2 + [[3.0, 5.0]] * 4 + [[0.1, 4.0]] * 5, dtype=torch.float64)
    alarms = decide(scores, 3, novelty=novelty, unknown_threshold=2.0).tolist()
    # joint 1 (code K + 2 = 4) once its novelty has been above 2 for 3 patterns; joint 0's run ends
    # at pattern 6; the catalogue's declaration takes precedence once output 1 is ready (pattern 8)
    assert alarms == [0, 0, 0, 0, 4, 4, 4, 4, 1, 1, 1]
    assert decide(scores, 3).tolist() == [0] * 8 + [1] * 3  # without the rule
    with pytest.raises(ValueError, match="novelty: expected shape"):
        decide(scores, 3, novelty=novelty[:5], unknown_threshold=2.0)


def test_unknown_fault_rule_waits_its_own_run_length():
    scores = scores_from("......11111")
    novelty = torch.tensor([[0.5, 0.2]] * 2 + [[3.0, 5.0]] * 4 + [[0.1, 4.0]] * 5, dtype=torch.float64)
    # joint 1 above 2 from pattern 2: declared after 4 patterns, at 5, not at 4 as with N = 3
    assert decide(scores, 3, novelty=novelty, unknown_threshold=2.0, unknown_consecutive=4).tolist() == \
        [0, 0, 0, 0, 0, 4, 4, 4, 1, 1, 1]
    # waiting past the catalogue's declaration (pattern 8), the rule declares nothing
    assert decide(scores, 3, novelty=novelty, unknown_threshold=2.0, unknown_consecutive=9).tolist() == \
        [0] * 8 + [1] * 3


def test_step_decision_with_novelty_is_the_batched_rule():
    g = torch.Generator().manual_seed(3)
    scores = torch.rand(300, 2, generator=g, dtype=torch.float64) * 0.7
    novelty = torch.rand(300, 3, generator=g, dtype=torch.float64) * 3
    batched = decide(scores, 2, novelty=novelty, unknown_threshold=1.5)
    assert bool((batched > 2).any()) and bool(((batched == 1) | (batched == 2)).any())  # both kinds occur
    runs = [0] * 5
    stepped = [step_decision(scores[t].tolist(), runs, 2, 0.5, novelty[t].tolist(), 1.5) for t in range(300)]
    assert stepped == batched.tolist()
    waiting = decide(scores, 2, novelty=novelty, unknown_threshold=1.5, unknown_consecutive=4)
    assert waiting.tolist() != batched.tolist()
    runs = [0] * 5
    assert [step_decision(scores[t].tolist(), runs, 2, 0.5, novelty[t].tolist(), 1.5, 0.0, 4)
            for t in range(300)] == waiting.tolist()


def test_residual_gate_holds_the_catalogue_outputs_until_the_residual_shows():
    scores = scores_from("1111111111")
    novelty = torch.tensor([[0.5, 0.2]] * 4 + [[0.5, 2.5]] * 3 + [[1.9, 0.1]] + [[3.0, 0.0]] * 2, dtype=torch.float64)
    # output 1 counts from pattern 4 (joint 1 reaches 2), its run resets at pattern 7 (no joint at 2)
    assert decide(scores, 3, novelty=novelty, residual_gate=2.0).tolist() == [0] * 6 + [1] + [0] * 3
    assert decide(scores, 3, novelty=novelty).tolist() == [0, 0] + [1] * 8  # without the gate
    evident = evident_scores(scores, novelty, 2.0)
    assert evident[:, 0].tolist() == [0.0] * 4 + [0.9] * 3 + [0.0] + [0.9] * 2
    with pytest.raises(ValueError, match="novelty: expected shape .* with a residual_gate"):
        decide(scores, 3, residual_gate=2.0)


def test_step_decision_with_the_gate_is_the_batched_rule():
    g = torch.Generator().manual_seed(4)
    scores = torch.rand(300, 2, generator=g, dtype=torch.float64) * 0.8 + 0.1
    novelty = torch.rand(300, 3, generator=g, dtype=torch.float64) * 3
    for unknown in (None, 2.5):
        batched = decide(scores, 2, novelty=novelty, unknown_threshold=unknown, residual_gate=1.2)
        assert batched.tolist() != decide(scores, 2, novelty=novelty, unknown_threshold=unknown).tolist()
        runs = [0] * (2 + (3 if unknown else 0))
        stepped = [step_decision(scores[t].tolist(), runs, 2, 0.5, novelty[t].tolist(), unknown or float("inf"), 1.2)
                   for t in range(300)]
        assert stepped == batched.tolist()
