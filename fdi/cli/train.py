"""`fdi train`: train and evaluate the FDI detector of Terra & Tinós on a simulated arm (the Hydra app).

    fdi train +robot=puma560 rbf=som
    fdi train experiment=paper_twolink rbf=fs seed=3
    fdi train -m +robot=twolink rbf.radius_scale=0.5,1,2 seed=1,2,3

(`python scripts/train.py ...` runs the same app.) The configs are the repository's conf/, found
from the package's location (fdi is installed editable from the repository).

Writes config.json, metrics.json, detector.pt, figures/ and a TensorBoard log into the run
directory (outputs/runs/<run_name>/<time>/: <robot>_<method>, or the name of an experiment preset
other than the paper's); metrics.json, written last, marks the run finished. A bad config or a
directory that already holds a finished run gets a one-line message and exit code 2, and leaves no
trace: no new run directory, no line in the finished run's log. A directory without metrics.json
(the process was killed) is reused: what the unfinished run left there is removed first. Ctrl-C
stops a run (or a sweep) at any stage with a one-line message and exit code 130, leaving no
metrics.json.

In a multirun (-m) every job runs into <sweep dir>/<job num>/ and returns the configured
`objective` (what a sweeper minimises). A job that fails, for any reason, does not stop the others:
it writes error.json into its directory and returns NaN (or re-raises, with `on_job_failure: raise`,
which Optuna needs to record a failed trial). The sweep's summary marks it; see fdi/sweep/.
A sweep that stopped (Ctrl-C, a killed or preempted job) is resumed by running it again into its
directory, `hydra.sweep.dir=<sweep dir> resume=true`: the jobs that finished there with the same
overrides return their objective from their metrics.json without running again.
"""

from __future__ import annotations

import difflib
import logging
import math
import re
import shutil
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from fdi import sweep
from fdi.errors import ConfigError

sweep.register_resolvers()  # conf/hydra/default.yaml's sweep directory uses fdi.new_dir

log = logging.getLogger("fdi.train")
INTERRUPTED_STATUS = 130  # 128 + SIGINT, what a shell reports for a process stopped by Ctrl-C


class Interrupted(BaseException):
    """Ctrl-C (SIGINT) during a run, raised in its place of KeyboardInterrupt: Lightning answers a
    KeyboardInterrupt with a shutdown message of its own and exit status 1, and passes this on."""


@contextmanager
def interrupts_raised() -> Iterator[None]:
    """SIGINT raises Interrupted while inside (only the main thread can handle signals)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise Interrupted
    previous = signal.signal(signal.SIGINT, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def job_config(cfg: DictConfig) -> dict:
    """The composed config as plain data, with the settings that depend on the Hydra job filled in:
    threads per job from the launcher, the TensorBoard directory (one tree per sweep)."""
    try:
        plain = OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException as err:  # e.g. an interpolation that does not resolve
        raise ConfigError(str(err)) from None
    hydra_cfg = HydraConfig.get()
    plain["threads"] = sweep.job_threads(plain.get("threads"), hydra_cfg.launcher)
    logger = plain.setdefault("logger", {})
    logger["dir"] = logger.get("dir") or sweep.job_log_dir(hydra_cfg)
    return plain


def holds_only_an_empty_log(run_dir: Path) -> bool:
    """Whether `run_dir` holds nothing but Hydra's empty job log, i.e. Hydra made it for this job."""
    files = list(run_dir.iterdir()) if run_dir.is_dir() else []
    return all(f.is_file() and f.suffix == ".log" and f.stat().st_size == 0 for f in files)


def leave_run_dir(run_dir: Path, *, remove: bool) -> None:
    """Stop filing log records in `run_dir` (Hydra's job log there), so that a refused run leaves a
    finished run's log as it was; with `remove`, delete the directory, which this job made and which
    holds no result."""
    root = logging.getLogger()
    for handler in [h for h in root.handlers if isinstance(h, logging.FileHandler)]:
        if Path(handler.baseFilename).resolve().parent == run_dir.resolve():
            root.removeHandler(handler)
            handler.close()
    if remove:
        shutil.rmtree(run_dir, ignore_errors=True)


CONF = Path(__file__).resolve().parents[2] / "conf"  # the repository's conf/, beside the fdi package


CHOICES = {  # the config groups a user picks from; a robot brings its own data, mlp, detector and rbf/radii
    "+robot": "the arm (urdf: with robot.urdf=PATH)",
    "experiment": "a whole preset (docs/REPRODUCTION.md, docs/DETECTION.md)",
    "residual": "the residual generator (docs/DETECTION.md)",
    "rbf": "how the RBFN's centres are chosen (docs/rbf.md)",
    "hparams_search": "an Optuna search over the radii and the SOM's schedules, with -m (docs/sweeps.md)",
    "trainer": "the Lightning trainer's settings",
}


def options(group: str) -> list[str]:
    """The options of a config group: its conf/<group>/*.yaml but the shared ones (named _*)."""
    return sorted(path.stem for path in (CONF / group).glob("*.yaml") if not path.stem.startswith("_"))


def help_text() -> str:
    """`fdi train --help`: the options of each group a user picks from, and where the keys are."""
    rows = [f"  {group}={'|'.join(options(group.lstrip('+')))}\n      {text}" for group, text in CHOICES.items()]
    return "\n".join([
        "fdi train: train and evaluate the FDI detector on a simulated arm (also python scripts/train.py).",
        "Arguments are Hydra overrides; -m sweeps (docs/sweeps.md).", "",
        "  fdi train +robot=puma560 rbf=som            the paper's detector",
        "  fdi train experiment=robust_puma560         the detector for ordinary operation", "",
        "Choices (group=option):", *rows, "",
        "Override any key of the composed config (foo.bar=value); `fdi train OVERRIDES --cfg job` prints it."])


def check_group_choices(args: Sequence[str]) -> None:
    """Exit 2 with the choices for a config group option that does not exist (`residual=kalman`):
    Hydra's own message for it is a traceback-like error with exit code 1."""
    for arg in args:
        match = re.fullmatch(r"[+~]{0,2}([A-Za-z_]+)=([\w,.-]+)", arg)
        if not match or not (CONF / match[1]).is_dir():
            continue
        choices = options(match[1])
        for choice in match[2].split(","):
            if choice not in choices and choice != "null":
                print(f"fdi train: {match[1]}={choice}: no such option; choose from {', '.join(choices)}",
                      file=sys.stderr)
                sys.exit(2)


def check_keys(args: Sequence[str]) -> None:
    """Exit 2 with one line naming the closest valid key for an override of a key the composed config
    lacks (`rbf.radus_scale=2`), or the keys of a group of settings given one value (`rbf.radii=[...]`):
    Hydra's own message is several lines with exit code 1 and advises a `+` that would add the typo."""
    groups = {path.name for path in CONF.iterdir() if path.is_dir()}
    values = dict(a.split("=", 1) for a in args if re.fullmatch(r"[A-Za-z_][\w.]*=.*", a))
    keys = [k for k in values if k not in groups and not k.startswith("hydra.")]
    if not keys:
        return
    from hydra import compose, initialize_config_dir
    selections = [a for a in args if "=" in a and not a.startswith("-") and a.split("=", 1)[0] not in keys]
    try:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose("train", overrides=selections)
    except Exception:  # noqa: BLE001 - a bad selection is Hydra's to report, as without this check
        return
    missing = object()
    for key in keys:
        node = OmegaConf.select(cfg, key, default=missing, throw_on_resolution_failure=False)
        if isinstance(node, DictConfig) and not values[key].startswith("{"):
            first = next(iter(node.keys()), "KEY")
            print(f"fdi train: {key}: a group of settings ({', '.join(map(str, node.keys()))}), not one value; "
                  f"set one of them, e.g. {key}.{first}={values[key]}", file=sys.stderr)
            sys.exit(2)
        if node is not missing:
            continue
        parent, _, leaf = key.rpartition(".")
        node = OmegaConf.select(cfg, parent, throw_on_resolution_failure=False) if parent else cfg
        if isinstance(node, DictConfig) and leaf in map(str, node.keys()):  # a mandatory value (`???`)
            continue                                                          # the override sets
        print(f"fdi train: {key}: no such key; {closest_key(cfg, key)} (+{key}=... adds a new one)", file=sys.stderr)
        sys.exit(2)


def closest_key(cfg: DictConfig, key: str) -> str:
    """What to say of `key`, which `cfg` lacks: the key with the closest name where the config stops
    matching it, else a key of the same name elsewhere (a setting of another group), else the keys
    that are there."""
    parts = key.split(".")
    depth = len(parts) - 1  # the deepest part of the key that is there
    while depth and not isinstance(OmegaConf.select(cfg, ".".join(parts[:depth]), throw_on_resolution_failure=False),
                                   DictConfig):
        depth -= 1
    parent = ".".join(parts[:depth])
    known = [str(k) for k in (OmegaConf.select(cfg, parent) if parent else cfg).keys()]
    close = difflib.get_close_matches(parts[depth], known, n=1)
    if close:
        return f"did you mean {'.'.join([*parts[:depth], close[0], *parts[depth + 1:]])}?"
    elsewhere = [path for path in key_paths(OmegaConf.to_container(cfg)) if path.rpartition(".")[2] == parts[-1]]
    if elsewhere:
        return f"did you mean {elsewhere[0]}?"
    return f"{parent or 'the config'} has {', '.join(known)}"


def key_paths(tree: dict, prefix: str = "") -> Iterator[str]:
    """Every dotted key path of a nested dict (not into lists)."""
    for k, v in tree.items():
        yield f"{prefix}{k}"
        if isinstance(v, dict):
            yield from key_paths(v, f"{prefix}{k}.")


@hydra.main(version_base="1.3", config_path=str(CONF), config_name="train")
def main(cfg: DictConfig) -> float:
    from fdi import pipeline, progress  # after Hydra has parsed the command line: --help stays fast
    # lightning gives its package logger a console handler of its own; Hydra's root handlers already
    # print its messages and file them in the run's train.log: without this each line shows twice
    logging.getLogger("lightning").handlers.clear()
    progress.quiet_third_party()
    progress.log_warnings()

    hydra_cfg = HydraConfig.get()
    run_dir = hydra_cfg.runtime.output_dir
    multirun = hydra_cfg.mode == RunMode.MULTIRUN
    new_dir = holds_only_an_empty_log(Path(run_dir))
    try:
        with interrupts_raised():
            pipeline.check_robot(cfg)  # before job_config resolves interpolations that need the robot
            plain = job_config(cfg)
            sweep.check_failure_mode(plain.get("on_job_failure"))
            weights = sweep.check_objective(plain.get("objective"))
            finished = sweep.finished_metrics(run_dir, hydra_cfg.overrides.task) if multirun and plain.get(
                sweep.RESUME_KEY) else None
            if finished is not None:
                log.info("job %s finished before with these overrides: skipped (resume), results in %s",
                         hydra_cfg.job.num, run_dir)
                return sweep.objective(finished, weights)
            metrics = pipeline.run(plain, run_dir)
    except Interrupted:
        again = (f"resume with hydra.sweep.dir={hydra_cfg.sweep.dir} {sweep.RESUME_KEY}=true" if multirun
                 else "run again into it to start over")
        log.error("interrupted (Ctrl-C): %s holds no finished run; %s", run_dir, again)
        sys.exit(INTERRUPTED_STATUS)
    except Exception as err:
        clear = isinstance(err, (ConfigError, pipeline.RunExistsError))
        if not multirun:
            if not clear:
                raise
            leave_run_dir(Path(run_dir), remove=new_dir)  # a run directory is written once, by a run
            log.error("%s", err)
            sys.exit(2)
        if clear:
            log.error("%s", err)
        else:
            log.exception("job failed")  # the traceback goes to the job's log
        sweep.record_failure(run_dir, err, hydra_cfg.overrides.task)
        if cfg.get("on_job_failure") == "raise":
            raise
        return math.nan
    for m in (m for m in metrics.values() if isinstance(m, dict) and "split" in m):  # the evaluated splits
        log.info("%s: false alarms in %d/%d runs, missed %s/%d, misisolated %s, delay median %s samples, faults "
                 "outside the catalogue detected %s/%d", m["split"], m["false_alarm_runs"], m["runs"], m["missed_any"],
                 m["catalogue_runs"], m["misisolated"], m["delay_median_samples"], m["unknown_detected"],
                 m["unknown_runs"])
    runs = metrics["test_runs"]  # the paper's rates are shares of all test runs
    log.info("false alarms %d/%d, missed %d/%d, misisolated %d/%d, mean delay %s samples; results in %s",
             metrics["false_alarms"], runs, metrics["missed"], runs, metrics["misisolated"], runs,
             metrics["mean_delay_samples"], run_dir)
    return sweep.objective(metrics, weights)


def run(argv: Sequence[str]) -> None:
    """The app on the command line `argv` (Hydra overrides and flags): Hydra reads it from sys.argv."""
    if not (CONF / "train.yaml").is_file():
        print(f"fdi train: no configs at {CONF}; install fdi editable from its repository (pip install -e .)",
              file=sys.stderr)
        sys.exit(2)
    if "--help" in argv or "-h" in argv:
        print(help_text())
        sys.exit(0)
    check_group_choices(argv)
    check_keys(argv)
    sys.argv[1:] = list(argv)
    main()
