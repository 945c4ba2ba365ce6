"""The sweep summary from hand-made job directories: statuses, per-job rows, mean ± std over seeds
(against numpy), the objective, the files and the after-the-fact script."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from fdi import sweep
from fdi.errors import ConfigError

PNG = b"\x89PNG\r\n\x1a\n"
WEIGHTS = {"false_alarm_rate": 1.0, "missed_rate": 1.0, "delay_fraction": 0.1}
# (radius_scale, seed, false_alarm_rate, missed_rate, mean delay, sse_test_mean per output)
FINISHED = [("0.5", "1", 0.0, 0.2, 4.0, [0.1, 0.2]),
            ("0.5", "2", 0.1, 0.2, 6.0, [0.2, 0.2]),
            ("0.5", "3", 0.2, 0.2, None, [0.3, 0.2]),
            ("2", "1", 0.5, 0.0, 8.0, [1.0, 1.0]),
            ("2", "2", 0.3, 0.1, 10.0, [2.0, 1.0])]
RUNS, PATTERNS = 10, 1000    # 100 decisions per test run


def metrics(far, missed, delay, sse):
    return {"test_runs": RUNS, "test_patterns": PATTERNS, "false_alarms": round(far * RUNS),
            "false_alarm_rate": far, "missed": round(missed * RUNS), "missed_rate": missed, "misisolated": 0,
            "misisolated_rate": 0.0, "mean_delay_samples": delay, "sse_test_mean": sse, "sse_test": [1.0, 2.0],
            "n_centers": 7, "wall_time_s": 1.5, "delays": [], "confusion": []}


def write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


def job_files(root, num, scale, seed):
    overrides = ["+robot=twolink", f"rbf.radius_scale={scale}", f"seed={seed}"]
    write(root / str(num) / "job.json", {"num": num, "overrides": overrides})
    return root / str(num), overrides


@pytest.fixture
def sweep_dir(tmp_path):
    """Five finished jobs, one failed (scale 2, seed 3), one still running (scale 2, seed 4)."""
    root = tmp_path / "sweep"
    for num, (scale, seed, far, missed, delay, sse) in enumerate(FINISHED):
        job_dir, _ = job_files(root, num, scale, seed)
        write(job_dir / "config.json", {"objective": WEIGHTS})
        write(job_dir / "metrics.json", metrics(far, missed, delay, sse))
    job_dir, overrides = job_files(root, 5, "2", "3")
    sweep.record_failure(job_dir, ConfigError("rbf.alpha0: expected a finite number > 0, got 'abc'"),
                         overrides)
    job_files(root, 6, "2", "4")
    (root / "tensorboard" / "0").mkdir(parents=True)  # not a job
    return root


def expected_objective(far, missed, delay):
    return far + missed + 0.1 * (1.0 if delay is None else delay / (PATTERNS / RUNS))


def test_jobs_are_collected_in_order_with_their_status(sweep_dir):
    jobs = sweep.collect(sweep_dir)
    assert [job["job"] for job in jobs] == list(range(7))
    assert [job["status"] for job in jobs] == ["ok"] * 5 + ["failed", "unfinished"]
    assert jobs[5]["error"] == "ConfigError: rbf.alpha0: expected a finite number > 0, got 'abc'"
    assert jobs[6]["error"] == "" and jobs[6]["false_alarm_rate"] is None
    for job, (scale, seed, far, missed, delay, sse) in zip(jobs, FINISHED):
        assert job["overrides"] == {"+robot": "twolink", "rbf.radius_scale": scale, "seed": seed}
        assert job["sse_test_mean"] == pytest.approx(sum(sse))
        assert job["objective"] == pytest.approx(expected_objective(far, missed, delay), rel=1e-12)


def test_summary_files_hold_every_job_and_the_statistics_over_seeds(sweep_dir):
    files = sweep.summarize(sweep_dir)
    assert sorted(f.name for f in files) == ["summary.csv", "summary.md", "summary_groups.csv",
                                             "summary_rbf.radius_scale.png"]
    assert (sweep_dir / "summary_rbf.radius_scale.png").read_bytes()[:8] == PNG

    rows = list(csv.DictReader((sweep_dir / "summary.csv").open()))
    assert [r["status"] for r in rows] == ["ok"] * 5 + ["failed", "unfinished"]
    assert [r["rbf.radius_scale"] for r in rows] == ["0.5", "0.5", "0.5", "2", "2", "2", "2"]
    assert rows[5]["error"].startswith("ConfigError: rbf.alpha0") and rows[5]["false_alarm_rate"] == ""
    assert float(rows[1]["false_alarm_rate"]) == 0.1 and rows[2]["mean_delay_samples"] == ""

    groups = {r["rbf.radius_scale"]: r for r in csv.DictReader((sweep_dir / "summary_groups.csv").open())}
    assert sorted(groups) == ["0.5", "2"] and "seed" not in groups["2"]
    assert (groups["0.5"]["jobs"], groups["0.5"]["ok"], groups["2"]["jobs"], groups["2"]["ok"]) == ("3", "3", "4", "2")
    for scale, members in (("0.5", FINISHED[:3]), ("2", FINISHED[3:])):
        far = np.array([m[2] for m in members])
        delays = np.array([m[4] for m in members if m[4] is not None])
        sse = np.array([sum(m[5]) for m in members])
        objective = np.array([expected_objective(*m[2:5]) for m in members])
        for name, values in (("false_alarm_rate", far), ("mean_delay_samples", delays), ("sse_test_mean", sse),
                             ("objective", objective)):
            assert float(groups[scale][f"{name}_mean"]) == pytest.approx(values.mean(), rel=1e-12)
            assert float(groups[scale][f"{name}_std"]) == pytest.approx(values.std(ddof=1), rel=1e-12)
    assert float(groups["0.5"]["missed_rate_std"]) == 0.0

    md = (sweep_dir / "summary.md").read_text()
    assert "7 jobs, 5 finished, 2 failed or unfinished" in md and "Common overrides: `+robot=twolink`" in md
    assert "| 0.5 | 3 (3) | 10 ± 10 % | 20 ± 0 % |" in md
    assert "| 5 | 2 | 3 | failed |" in md and "rbf.alpha0: expected a finite number > 0, got 'abc'" in md
    assert "| 6 | 2 | 4 | unfinished |" in md
    assert "Lowest objective: job 0" in md


def test_a_finished_job_is_found_again_by_its_overrides(sweep_dir):
    job_dir, overrides = sweep_dir / "0", ["+robot=twolink", "rbf.radius_scale=0.5", "seed=1"]
    found = sweep.finished_metrics(job_dir, [*reversed(overrides), "resume=true"])  # order and resume aside
    assert found == json.loads((job_dir / "metrics.json").read_text())
    assert sweep.finished_metrics(sweep_dir / "5", ["+robot=twolink", "rbf.radius_scale=2", "seed=3"]) is None
    with pytest.raises(ConfigError, match=r"resume: .*0 holds a job that finished with other overrides "
                                                r"\(differing: rbf.radius_scale, seed\)"):
        sweep.finished_metrics(job_dir, ["+robot=twolink", "rbf.radius_scale=2", "seed=3"])


def test_a_job_start_keeps_a_finished_record_and_drops_an_old_failure(sweep_dir):
    before = (sweep_dir / "0" / "job.json").read_bytes()
    sweep.jobs.record_start(sweep_dir / "0", 0, ["rbf.radius_scale=2"])
    assert (sweep_dir / "0" / "job.json").read_bytes() == before
    sweep.jobs.record_start(sweep_dir / "5", 5, ["rbf.radius_scale=2", "seed=3"])
    assert not (sweep_dir / "5" / "error.json").exists()
    assert json.loads((sweep_dir / "5" / "job.json").read_text())["overrides"] == ["rbf.radius_scale=2", "seed=3"]


def test_failure_record_never_marks_a_finished_run(sweep_dir):
    assert sweep.record_failure(sweep_dir / "0", RuntimeError("late"), []) is None
    assert not (sweep_dir / "0" / "error.json").exists()


def test_the_command_rebuilds_a_summary_and_says_a_job_is_missing(sweep_dir, tmp_path, capsys):
    from fdi.cli import summarize as script
    assert script.main([str(sweep_dir)]) == 1
    assert "| 6 | 2 | 4 | unfinished |" in capsys.readouterr().out
    assert (sweep_dir / "summary.md").exists()
    (tmp_path / "empty").mkdir()
    assert script.main([str(tmp_path / "empty")]) == 2
    assert "no job directories" in capsys.readouterr().err


def test_a_seed_only_sweep_is_one_group_plotted_against_the_seed(tmp_path):
    root = tmp_path / "seeds"
    for num, (_, seed, far, missed, delay, sse) in enumerate(FINISHED[:3]):
        job_dir, _ = job_files(root, num, "1", seed)
        write(job_dir / "metrics.json", metrics(far, missed, delay, sse))
    files = sweep.summarize(root)
    assert "summary_seed.png" in [f.name for f in files]
    groups = list(csv.DictReader((root / "summary_groups.csv").open()))
    assert len(groups) == 1 and groups[0]["jobs"] == "3"
    assert math.isclose(float(groups[0]["false_alarm_rate_mean"]), 0.1)
    assert groups[0]["objective_mean"] == ""   # no config.json: no objective weights to apply
