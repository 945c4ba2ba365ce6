"""Multiruns of the real app on the tiny experiment, as subprocesses: the basic and joblib launchers,
failing jobs, the Optuna search, and the single-run error contract (in-process)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest
import yaml

from fdi import sweep
from tests.sweep.conftest import TINY, run_app, run_in_process

pytestmark = pytest.mark.slow  # runs the app's sweeps end to end: left out by -m "not slow"


def summary_rows(sweep_dir: Path) -> list[dict]:
    return list(csv.DictReader((sweep_dir / "summary.csv").open()))


def tensorboard_run(log_dir: Path) -> tuple[dict, dict]:
    """(hparams, final scalars) of one TensorBoard run directory, as TensorBoard reads them."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams import plugin_data_pb2
    acc = EventAccumulator(str(log_dir), size_guidance={"tensors": 0, "scalars": 0})
    acc.Reload()
    content = acc.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    start = plugin_data_pb2.HParamsPluginData.FromString(content).session_start_info
    hparams = {k: v.WhichOneof("kind") and getattr(v, v.WhichOneof("kind")) for k, v in start.hparams.items()}
    scalars = {tag: acc.Scalars(tag)[-1].value for tag in acc.Tags()["scalars"] if tag.startswith("metrics/")}
    return hparams, scalars


def test_basic_multirun_two_jobs_one_summary_one_log_tree(tmp_path, cache_dir):
    base = tmp_path / "sweeps" / "s"
    base.mkdir(parents=True)          # taken, as by a sweep started in the same second
    done = run_app("-m", *TINY, f"cache_dir={cache_dir}", "threads=1", "rbf.radius_scale=0.5,1",
                   f"hydra.sweep.dir=${{fdi.new_dir:{base}}}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    root = Path(f"{base}_2")
    assert list(base.iterdir()) == []
    assert sorted(p.parent.name for p in root.glob("*/metrics.json")) == ["0", "1"]

    rows = summary_rows(root)
    assert [(r["job"], r["rbf.radius_scale"], r["status"]) for r in rows] == [("0", "0.5", "ok"), ("1", "1", "ok")]
    for row in rows:
        job_dir = root / row["job"]
        metrics = json.loads((job_dir / "metrics.json").read_text())
        config = json.loads((job_dir / "config.json").read_text())
        assert float(row["false_alarm_rate"]) == metrics["false_alarm_rate"]
        assert float(row["sse_test_mean"]) == pytest.approx(sum(metrics["sse_test_mean"]), rel=1e-12)
        assert float(row["objective"]) == pytest.approx(sweep.objective(metrics, config["objective"]), rel=1e-12)
        # One TensorBoard tree for the sweep, a run per job, with its hparams and final metrics.
        log_dir = root / "tensorboard" / row["job"]
        assert config["logger"]["dir"] == str(log_dir) and not (job_dir / "tensorboard").exists()
        hparams, scalars = tensorboard_run(log_dir)
        assert hparams["rbf.radius_scale"] == float(row["rbf.radius_scale"]) and hparams["rbf.method"] == "som"
        assert scalars["metrics/false_alarm_rate"] == pytest.approx(metrics["false_alarm_rate"])
        assert scalars["metrics/missed_rate"] == pytest.approx(metrics["missed_rate"])
    md = (root / "summary.md").read_text()
    assert len(re.findall(r"^\| [01] \| (0\.5|1) \| ok \|", md, flags=re.M)) == 2
    assert (root / "summary_rbf.radius_scale.png").read_bytes()[:4] == b"\x89PNG"


def test_joblib_runs_two_jobs_in_parallel_processes_sharing_the_cores(tmp_path, cache_dir):
    done = run_app("-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", *TINY, f"cache_dir={cache_dir}",
                   "rbf.radius_scale=0.5,1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    sweeps = list((tmp_path / "outputs" / "multirun").iterdir())
    assert len(sweeps) == 1 and re.fullmatch(r"\d{4}-\d\d-\d\d_\d\d-\d\d-\d\d", sweeps[0].name)
    root = sweeps[0]
    assert sorted(p.parent.name for p in root.glob("*/metrics.json")) == ["0", "1"]
    assert [r["status"] for r in summary_rows(root)] == ["ok", "ok"]
    threads = {json.loads((root / j / "config.json").read_text())["threads"] for j in "01"}
    assert threads == {sweep.job_threads(None, {"n_jobs": 2})}
    # TensorBoard names event files ...tfevents.<time>.<host>.<pid>.<n>: the jobs ran in two processes.
    pids = {p.name.split(".")[-2] for j in "01" for p in (root / "tensorboard" / j).glob("events.out.tfevents.*")}
    assert len(pids) == 2


def test_failing_jobs_are_marked_and_the_others_finish(tmp_path, cache_dir):
    base = tmp_path / "failing"
    done = run_app("-m", *TINY, f"cache_dir={cache_dir}", "threads=1", "rbf.radius_scale=1,abc", "mlp.lr=0.01,-1",
                   f"hydra.sweep.dir=${{fdi.new_dir:{base}}}", cwd=tmp_path)
    assert done.returncode == 1, done.stderr[-3000:]
    assert "3 of 4 jobs did not finish" in done.stdout + done.stderr
    rows = {(r["rbf.radius_scale"], r["mlp.lr"]): r for r in summary_rows(base)}
    assert sorted(rows) == [("1", "-1"), ("1", "0.01"), ("abc", "-1"), ("abc", "0.01")]
    assert rows["1", "0.01"]["status"] == "ok" and (base / rows["1", "0.01"]["job"] / "metrics.json").exists()
    for key in (("abc", "0.01"), ("abc", "-1")):   # caught by the config check, before any training
        row = rows[key]
        assert row["status"] == "failed"
        assert row["error"] == "ConfigError: rbf.radius_scale: expected a finite number > 0, got 'abc'"
        assert not (base / row["job"] / "metrics.json").exists()
        assert "rbf.radius_scale: expected a finite number > 0" in (base / row["job"] / "train.log").read_text()
    late = rows["1", "-1"]                          # a value only the optimiser rejects, as it starts
    assert late["status"] == "failed" and re.search(r"lr|learning rate", late["error"])
    record = json.loads((base / late["job"] / "error.json").read_text())
    assert "Traceback" in record["traceback"] and "mlp.lr=-1" in record["overrides"]
    md = (base / "summary.md").read_text()
    assert md.count("| failed |") == 3 and "| ok |" in md


def test_optuna_search_minimises_what_the_app_returns(tmp_path, cache_dir):
    base = tmp_path / "optuna"
    done = run_app("hparams_search=som_tpe", *TINY, f"cache_dir={cache_dir}", "threads=1", "hydra.sweeper.n_trials=2",
                   f"hydra.sweep.dir=${{fdi.new_dir:{base}}}", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = summary_rows(base)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert rows[0]["rbf.radius_scale"] != rows[1]["rbf.radius_scale"]    # two proposals of the search
    best = yaml.safe_load((base / "optimization_results.yaml").read_text())
    assert best["best_value"] == pytest.approx(min(float(r["objective"]) for r in rows), rel=1e-12)


def test_a_single_run_keeps_its_exit_code_2_and_raises_unexpected_errors(tmp_path, cache_dir):
    with pytest.raises(SystemExit) as exit_info:
        run_in_process(tmp_path / "run1", *TINY, f"cache_dir={cache_dir}", "rbf.alpha0=abc")
    assert exit_info.value.code == 2 and not (tmp_path / "run1" / "error.json").exists()
    with pytest.raises(ValueError, match="learning rate"):
        run_in_process(tmp_path / "run2", *TINY, f"cache_dir={cache_dir}", "mlp.lr=-1")
    assert not (tmp_path / "run2" / "error.json").exists()
