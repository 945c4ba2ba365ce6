import numpy as np
import pytest
import torch

from fdi.evaluate.metrics import operation_metrics, roc_auc, run_metrics


def runs(*rows: str) -> torch.Tensor:
    return torch.tensor([[int(c) for c in row] for row in rows])


def test_hand_made_detections():
    labels = runs(
        "00000000",  # fault-free, quiet
        "00000000",  # fault-free, false alarm
        "00111111",  # fault 1, detected after 3 samples
        "00222222",  # fault 2, missed
        "00111111",  # fault 1, first mis-isolated as 2, then detected
        "00222200",  # fault 2, detected; declaration outlasts the fault: no false alarm
    )
    alarms = runs(
        "00000000",
        "00011000",
        "00000111",
        "00000000",
        "00022011",
        "00002222",
    )
    m = run_metrics(alarms, labels, n_faults=2)
    assert (m.test_runs, m.faulty_runs) == (6, 4)
    assert (m.false_alarms, m.missed, m.misisolated) == (1, 1, 1)
    assert m.false_alarm_rate == pytest.approx(1 / 6)
    assert m.missed_rate == pytest.approx(1 / 6)
    assert m.delays == [3, 4, 2]
    assert m.mean_delay_samples == pytest.approx(3.0)
    assert m.confusion == [[1, 1, 0], [0, 1, 1], [1, 0, 1]]


def test_confusion_rows_count_runs():
    labels = runs("0000", "0111", "0222", "0222")
    alarms = runs("0000", "0011", "0000", "0111")
    m = run_metrics(alarms, labels, n_faults=2)
    assert m.confusion == [[1, 0, 0], [0, 1, 0], [1, 1, 0]]
    assert m.misisolated == 1 and m.missed == 2
    assert sum(map(sum, m.confusion)) == m.test_runs


def test_alarm_before_onset_in_a_faulty_run_is_a_false_alarm():
    m = run_metrics(runs("1100111"), runs("0000111"), n_faults=1)
    assert m.false_alarms == 1 and m.missed == 0 and m.delays == [0]


def test_no_detections_gives_no_delay():
    m = run_metrics(runs("000"), runs("011"), n_faults=1)
    assert m.mean_delay_samples is None and m.missed == 1


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="alarms and labels"):
        run_metrics(runs("00"), runs("000"), n_faults=1)
    with pytest.raises(ValueError, match="labels must lie in 0..1"):
        run_metrics(runs("00"), runs("02"), n_faults=1)
    with pytest.raises(ValueError, match="more than one fault class"):
        run_metrics(runs("000"), runs("012"), n_faults=2)


# ----------------------------------------------------------------------------- operation_metrics
def test_operation_metrics_hand_computed():
    # classes 1, 2 in the catalogue, 3 outside it; dt = 0.1 s
    labels = runs(
        "0000000000",  # fault-free: a false alarm at 3 (one event, held to 5), another at 8
        "0000011111",  # class 1 from 5: detected at 7 (delay 2)
        "0001111111",  # class 1 from 3: first declared 2 (misisolated), then 1 at 8 (delay 5)
        "0000002222",  # class 2 from 6: nothing declared (missed)
        "0000002222",  # class 2 from 6: declared at 6 (delay 0)
        "0000333333",  # class 3 (unknown) from 4: declared "unknown" (code 9) at 6
        "0000333333",  # class 3: not declared
        "0000000111",  # class 1 that does not change the motion: left out
    )
    alarms = runs(
        "0001110010",
        "0000000111",
        "0000022011",
        "0000000000",
        "0000002222",
        "0000009999",
        "0000000000",
        "0000000000",
    )
    changed = torch.tensor([False, True, True, True, True, True, True, False])
    m = operation_metrics(alarms, labels, 0.1, n_catalogue=2, changed=changed)
    fault_free_intervals = 10 + 5 + 3 + 6 + 6 + 4 + 4 + 7
    assert m.fault_free_hours == pytest.approx(fault_free_intervals * 0.1 / 3600)
    assert m.false_alarm_events == 2
    assert m.false_alarms_per_hour == pytest.approx(2 / m.fault_free_hours)
    assert (m.unchanged_runs, m.catalogue_runs, m.missed_any) == (1, 4, 1)
    assert m.missed_any_rate == pytest.approx(1 / 4)
    delays = np.array([2, 5, 0])
    assert m.delay_median_samples == pytest.approx(np.median(delays))
    assert m.delay_p95_samples == pytest.approx(np.percentile(delays, 95))
    assert m.delay_p95_ms == pytest.approx(np.percentile(delays, 95) * 100)
    assert m.isolation_accuracy == [pytest.approx(1 / 2), pytest.approx(1 / 2)]
    assert (m.unknown_runs, m.unknown_detected, m.unknown_detection_rate) == (2, 1, 0.5)
    assert m.auc is None
    assert (m.runs, m.false_alarm_runs, m.false_alarm_rate) == (8, 1, 1 / 8)
    assert (m.misisolated, m.misisolated_rate) == (1, 1 / 4)
    assert (m.first_right, m.first_right_rate) == (2, 2 / 4)  # runs 2 and 5; run 3 first declared class 2


def test_delay_from_evidence_counts_from_where_the_fault_shows():
    labels = runs("0011111111", "0001111111", "0000022222", "0111111111")
    alarms = runs("0000001111", "0000111111", "0000000222", "0000000000")
    evident = runs("0000011111", "0000011111", "0000022222", "0000001111")  # run 1 declared before it shows
    m = operation_metrics(alarms, labels, 0.01, n_catalogue=2, evident=evident)
    assert m.delay_median_samples == pytest.approx(np.median([4, 1, 2]))  # from the onsets 2, 3, 5
    assert m.delay_from_evidence_median_samples == pytest.approx(np.median([1, -1, 2]))  # run 3 missed: none
    assert operation_metrics(alarms, labels, 0.01, n_catalogue=2).delay_from_evidence_median_samples is None
    with pytest.raises(ValueError, match="evident: expected shape"):
        operation_metrics(alarms, labels, 0.01, n_catalogue=2, evident=evident[:, 1:])


def test_an_unknown_declaration_before_the_right_class_is_not_a_misisolation():
    m = operation_metrics(runs("00911", "00999"), runs("00111", "00111"), 0.01, n_catalogue=1)
    assert (m.missed_any, m.misisolated, m.isolation_accuracy) == (0, 0, [0.5])
    assert m.first_right == 0  # but it is not a right first declaration either
    assert m.delay_median_samples == 1  # to the first correct declaration


def test_operation_metrics_defaults_and_empty_cases():
    m = operation_metrics(runs("0000", "0000"), runs("0000", "0000"), 0.01, n_catalogue=1)
    assert m.false_alarms_per_hour == 0 and m.delay_median_samples is None and m.missed_any_rate is None
    assert m.isolation_accuracy == [None] and m.unknown_detection_rate is None
    # without `changed`, every faulty run counts
    m = operation_metrics(runs("0000"), runs("0111"), 0.01, n_catalogue=1)
    assert (m.catalogue_runs, m.missed_any, m.unchanged_runs) == (1, 1, 0)


def test_roc_auc_matches_sklearn():
    from sklearn.metrics import roc_auc_score
    g = torch.Generator().manual_seed(0)
    for ties in (False, True):
        neg = torch.randn(200, generator=g, dtype=torch.float64)
        pos = torch.randn(150, generator=g, dtype=torch.float64) + 0.7
        if ties:
            neg, pos = neg.round(decimals=1), pos.round(decimals=1)
        y = np.r_[np.zeros(len(neg)), np.ones(len(pos))]
        expected = roc_auc_score(y, np.r_[neg.numpy(), pos.numpy()])
        assert roc_auc(neg, pos) == pytest.approx(expected, abs=1e-12)
    assert roc_auc(torch.tensor([0.0, 1.0]), torch.tensor([2.0, 3.0])) == 1.0
    assert roc_auc(torch.tensor([1.0]), torch.tensor([1.0])) == 0.5


def test_operation_metrics_auc_over_fault_free_and_faulty_patterns():
    from sklearn.metrics import roc_auc_score
    labels = runs("0000", "0011", "0022")
    scores = torch.tensor([[[0.1, 0.0], [0.3, 0.2], [0.2, 0.1], [0.0, 0.4]],
                           [[0.2, 0.1], [0.0, 0.1], [0.9, 0.0], [0.35, 0.1]],
                           [[0.5, 0.0], [0.0, 0.0], [0.1, float("nan")], [0.0, 0.6]]], dtype=torch.float64)
    changed = torch.tensor([False, True, True])
    m = operation_metrics(torch.zeros(3, 4, dtype=torch.long), labels, 0.01, n_catalogue=2, scores=scores,
                          changed=changed)
    # fault-free patterns: run 0 all, runs 1 and 2 before sample 2; faulty: samples 2, 3 (one NaN left out)
    neg = [0.1, 0.3, 0.2, 0.4, 0.2, 0.1, 0.5, 0.0]
    pos = [0.9, 0.35, 0.6]
    assert m.auc == pytest.approx(roc_auc_score([0] * len(neg) + [1] * len(pos), neg + pos), abs=1e-12)


def test_operation_metrics_bad_inputs_are_named():
    with pytest.raises(ValueError, match="alarms and labels"):
        operation_metrics(runs("00"), runs("000"), 0.01, n_catalogue=1)
    with pytest.raises(ValueError, match="dt: expected a sample period"):
        operation_metrics(runs("00"), runs("00"), 0.0, n_catalogue=1)
    with pytest.raises(ValueError, match=r"changed: expected a \(1,\) bool tensor"):
        operation_metrics(runs("00"), runs("01"), 0.01, n_catalogue=1, changed=torch.tensor([1, 0]))
    with pytest.raises(ValueError, match="more than one fault class"):
        operation_metrics(runs("012"), runs("012"), 0.01, n_catalogue=2)
    with pytest.raises(ValueError, match="scores: expected"):
        operation_metrics(runs("00"), runs("01"), 0.01, n_catalogue=1, scores=torch.zeros(1, 3))
