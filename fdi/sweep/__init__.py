"""Hydra sweeps of the FDI experiment: per-job settings and records, the objective a sweeper
minimises, and the summary of a sweep directory (CSV, Markdown, PNG).

A multirun (`scripts/train.py -m ...`) runs each job into `<sweep dir>/<job num>/`. There:
- `job.json` (written by `SweepSummary.on_job_start`, before the job runs): its number and
  command-line overrides, so that a job killed from outside still shows up, as "unfinished";
- `metrics.json` (written last by `fdi.pipeline.run`): the job finished, status "ok";
- `error.json` (written by `scripts/train.py` when the job fails): status "failed", with the
  error's type and message.

A sweep run again into its directory with `resume=true` (`hydra.sweep.dir=<that directory>`) skips
the jobs that finished there with the same overrides (`jobs.finished_metrics`) and runs the others
into their directories again. `summarize(sweep_dir)` reads those files, so a summary can be rebuilt
at any time after the fact (`fdi summarize`); `SweepSummary.on_multirun_end` calls it
when a sweep ends.

- `objective`: the objective's terms and weights;
- `jobs`: the sweep directory and its resolver, threads and log directory per job, failure records;
- `summary`: the job and group tables (its figures are drawn by `fdi.plots.sweep_figure`);
- `callback`: the Hydra callback of conf/hydra/default.yaml.

The package imports no torch: the Hydra callback is instantiated on every start of the app.
"""

from fdi.sweep.callback import SweepSummary
from fdi.sweep.jobs import (ERROR_FILE, FAILURE_MODES, JOB_FILE, RESUME_KEY, available_cpus, check_failure_mode,
                            finished_metrics, job_log_dir, job_threads, new_directory, record_failure,
                            register_resolvers)
from fdi.sweep.objective import OBJECTIVE_TERMS, check_objective, objective, objective_term
from fdi.sweep.summary import SUMMARY_PREFIX, collect, summarize

__all__ = ["ERROR_FILE", "FAILURE_MODES", "JOB_FILE", "OBJECTIVE_TERMS", "RESUME_KEY", "SUMMARY_PREFIX",
           "SweepSummary", "available_cpus", "check_failure_mode", "check_objective", "collect",
           "finished_metrics", "job_log_dir", "job_threads", "new_directory", "objective", "objective_term",
           "record_failure", "register_resolvers", "summarize"]
