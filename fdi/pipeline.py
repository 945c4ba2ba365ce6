"""The FDI experiment end to end: simulate, train the residual generator, fit the RBFN on its
features, build the detector, calibrate its thresholds on the validation split (optional),
evaluate on the test split (the paper's metrics) and on the validation and further splits
(`operation_metrics`, under their names).

`run(cfg, run_dir)` is what `scripts/train.py` calls with the composed Hydra config (as plain
data). It writes into `run_dir`, once: `config.json`, `metrics.json`, `detector.pt`, the figures as
PNG, the two networks' checkpoints and a TensorBoard log. It refuses a directory that already
holds a finished run (metrics.json, written last) and reuses an unfinished one; every result file
appears atomically, so a failure loses nothing.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import os
import shutil
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.loggers import TensorBoardLogger

import fdi
from fdi import plots, progress, robots
from fdi.errors import ConfigError, config_errors
from fdi.files import CONFIG_FILE, METRICS_FILE, read_cache_entry, write_atomic, write_json
from fdi.datasets.patterns import RBFDataModule
from fdi.evaluate.calibrate import Calibration, calibrate, check_calibration
from fdi.detect.detector import Detector
from fdi.evaluate.metrics import operation_metrics, run_metrics
from fdi.detect.rule import check_rule, evident_scores
from fdi.detect.spec import DetectorSpec
from fdi.rbf.classifier import RBFClassifier
from fdi.rbf.callbacks import FSCallback, GRRCallback, LRRCallback, SOMCallback
from fdi.rbf.fit import check_options
from fdi.residuals import (GENERATORS, MLPResidual, ModelResidual, MomentumResidual, ResidualGenerator,
                           ResidualMLP, columns, train_hybrid_residual, train_mlp_residual)
from fdi.residuals.friction import MODES as FRICTION_BAND_MODES, fit_band, pattern_speed
from fdi.sim import Runs, nominal_model
from fdi.datasets import data_identity, identify_nominal, make_split, nominal_robot
from fdi.scalars import finite_number, integer
from fdi.datasets.derive import experiment_config

log = logging.getLogger(__name__)

CALLBACKS = {"fs": FSCallback, "som": SOMCallback, "grr": GRRCallback, "lrr": LRRCallback}
RBF_KEYS = {"method", "radii", "auto_radius", "radius_scale", "basis", "bias", "labels"}  # the rest: method options
SPLITS = ("mlp", "rbf_train", "rbf_test")
LABELS = ("onset", "effect")  # rbf.labels: RBFN targets from each fault's onset, or from where it shows
# What a run writes into its directory besides metrics.json (written last) and the TensorBoard log.
RUN_OUTPUTS = (CONFIG_FILE, "detector.pt", "checkpoints", "figures")


class RunExistsError(FileExistsError):
    """The run directory already holds a finished run."""


class FinalHParamsLogger(TensorBoardLogger):
    """TensorBoard logger that records hyper-parameters once, with the final metrics (the HParams
    tab), instead of once per `Trainer.fit` with placeholder metrics."""

    def log_hyperparams(self, params, metrics=None, step=None) -> None:
        if metrics is not None:
            super().log_hyperparams(params, metrics, step)


# --------------------------------------------------------------------------------- config
def check_robot(cfg: Mapping) -> None:
    """ConfigError saying how to choose a robot if the config has none (conf/train.yaml leaves it out
    of its defaults list). Works on the unresolved config too: its interpolations need the robot."""
    if "robot" not in cfg:
        raise ConfigError("no robot chosen: add +robot=twolink or +robot=puma560 "
                          "(or use experiment=paper_twolink / experiment=paper_puma560)")


def check_config(cfg: Mapping) -> None:
    """Raise ConfigError naming the first out-of-range value of the experiment config."""
    check_robot(cfg)
    detector, rbf, mlp = cfg["detector"], cfg["rbf"], cfg["mlp"]
    if rbf["method"] not in CALLBACKS:
        raise ConfigError(f"rbf.method: {rbf['method']!r} is not one of {sorted(CALLBACKS)}")
    check_residual(cfg["residual"])
    check_radii(rbf["radii"], cfg["residual"]["feature_scale"], list(detector["joints"]))
    with config_errors():
        finite_number("rbf.radius_scale", rbf["radius_scale"], above=0)
        finite_number("rbf.auto_radius", rbf.get("auto_radius", 1.0), above=0)
        integer("seed", cfg["seed"])
        check_options(rbf["method"], rbf_options(rbf), prefix="rbf.")
        for key in ("max_steps", "batch_size"):
            integer(f"mlp.{key}", mlp[key], at_least=1)
    if rbf.get("labels", "onset") not in LABELS:
        raise ConfigError(f"rbf.labels: {rbf['labels']!r} is not one of {list(LABELS)}")
    with config_errors("detector.n_consecutive / detector.threshold: "):
        check_rule(detector["n_consecutive"], detector["threshold"])
    if detector.get("residual_gate") is not None:
        with config_errors():
            finite_number("detector.residual_gate", detector["residual_gate"], above=0)
    if detector.get("unknown_consecutive") is not None:
        with config_errors():
            integer("detector.unknown_consecutive", detector["unknown_consecutive"], at_least=1)
    check_evaluation(cfg)


def check_radii(radii: Mapping, scale: str, joints: list[int]) -> None:
    """ConfigError unless `rbf.radii` has, for the inputs' scaling `scale` (residual.feature_scale),
    2·joints positive radii (residuals, then velocities), 2 (residual, velocity of every joint) or auto."""
    if not isinstance(radii, Mapping) or scale not in radii:
        raise ConfigError(f"rbf.radii: expected the radii of each input scaling, {{none: ..., std: ...}} "
                          f"(residual.feature_scale: {scale}), got {radii!r}")
    where, radii = f"rbf.radii.{scale}", radii[scale]
    if radii == "auto":
        return
    if not isinstance(radii, Sequence) or isinstance(radii, str) or len(radii) not in (2, 2 * len(joints)):
        raise ConfigError(f"{where}: expected {2 * len(joints)} values (residual then velocity of joints {joints}), "
                          f"2 (residual, velocity radius of every joint) or 'auto', got {radii!r}")
    with config_errors():
        for i, radius in enumerate(radii):
            finite_number(f"{where}[{i}]", radius, above=0)


def evaluation_splits(cfg: Mapping) -> list[str]:
    """The splits evaluated besides the paper's test split: the validation split, then the others."""
    ev = cfg.get("evaluation") or {}
    names = ([ev["validation"]] if ev.get("validation") else []) + list(ev.get("test") or [])
    return list(dict.fromkeys(names))


def check_evaluation(cfg: Mapping) -> None:
    """ConfigError for an evaluated split the robot config lacks, or calibration without validation."""
    data = cfg["robot"].get("data", {})
    for name in evaluation_splits(cfg):
        if name not in data:
            raise ConfigError(f"evaluation: split {name!r} is not in robot.data (which has {sorted(data)})")
    calibration = cfg["detector"].get("calibration") or {}
    if calibration.get("enabled"):
        if not (cfg.get("evaluation") or {}).get("validation"):
            raise ConfigError("detector.calibration.enabled needs a validation split (evaluation.validation)")
        with config_errors("detector.calibration."):
            check_calibration(calibration["false_alarm_rate"], calibration.get("unknown_margin"))


def check_residual(res: Mapping) -> None:
    """ConfigError for an unknown generator, input scaling or friction band."""
    if res["kind"] not in GENERATORS:
        raise ConfigError(f"residual.kind: {res['kind']!r} is not one of {sorted(GENERATORS)} (residual=...)")
    if res["feature_scale"] not in ("none", "std"):
        raise ConfigError(f"residual.feature_scale: {res['feature_scale']!r} is not 'none' or 'std'")
    band = (res.get("friction_band") or {}).get("mode", "none")
    if band not in ("none", *FRICTION_BAND_MODES):
        raise ConfigError(f"residual.friction_band.mode: {band!r} is not one of {['none', *FRICTION_BAND_MODES]}")


def rbf_options(rbf: Mapping) -> dict:
    """The centre-selection options of the `rbf` config (everything but the network's own keys)."""
    return {k: v for k, v in rbf.items() if k not in RBF_KEYS}


# --------------------------------------------------------------------------------- files
def claim_run_dir(run_dir: Path, log_dir: Path) -> None:
    """Create `run_dir`, or refuse it if it holds a finished run (its metrics.json): results are never
    overwritten. An unfinished run's files there (e.g. of a killed process) are removed first: its
    outputs, temporary files and TensorBoard events in `log_dir`, so that none mixes with the new run."""
    if (run_dir / METRICS_FILE).exists():
        raise RunExistsError(f"{run_dir} already holds a finished run ({METRICS_FILE}); choose another "
                             "directory (hydra.run.dir=...) or move it away; a resumed sweep (resume=true) skips it")
    for path in [*(run_dir / name for name in RUN_OUTPUTS), *run_dir.glob(".*.tmp"),
                 *log_dir.glob("events.out.tfevents.*"), log_dir / "hparams.yaml"]:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink(missing_ok=True)
    run_dir.mkdir(parents=True, exist_ok=True)


# --------------------------------------------------------------------------------- stages
def cache_root(cfg: Mapping) -> Path | None:
    """The cache directory (`cache_dir`, `~` expanded), or None when caching is off."""
    return None if cfg.get("cache_dir") is None else Path(cfg["cache_dir"]).expanduser()


def simulate_splits(cfg: Mapping, run_dir: Path | None = None) -> dict[str, Runs]:
    root, plant = cache_root(cfg), nominal_robot(cfg["robot"], run_dir)
    data = {}
    for name in dict.fromkeys([*SPLITS, *evaluation_splits(cfg)]):
        with progress.stage(f"simulating the {name} data set", unit="sample") as stage:
            data[name] = make_split(cfg["robot"], name, seed=cfg["seed"], cache_dir=root and root / "sim",
                                    plant=plant, progress=stage.update)
    return data


def mlp_cache_path(cfg: Mapping) -> Path | None:
    """Where the MLP trained for this config lives in the cache: a hash of everything its weights
    depend on (the robot's simulation settings, its MLP data set, the monitored joints, the MLP and
    trainer settings, the seed, the versions), not of the RBFN settings, so a sweep over radii or
    SOM schedules trains it once."""
    root = cache_root(cfg)
    if root is None or not cfg["mlp"].get("cache", True):
        return None
    robot = cfg["robot"]
    material = {"robot": {k: v for k, v in robot.items() if k != "data"},
                "data": data_identity(robot, "mlp"), "joints": cfg["detector"]["joints"], "mlp": cfg["mlp"],
                "trainer": cfg["trainer"].get("deterministic"), "seed": cfg["seed"],
                "versions": [fdi.__version__, torch.__version__, L.__version__]}
    key = hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()[:24]
    return root / "mlp" / f"{robot['name']}-{key}.pt"


def trainer(cfg: Mapping, logger: TensorBoardLogger, run_dir: Path, stage: str, **overrides) -> L.Trainer:
    """A Lightning trainer; its progress (when enable_progress_bar) is the `stage` of fdi.progress."""
    options = dict(cfg["trainer"], **overrides)
    if options.get("enable_progress_bar", True):
        options["callbacks"] = [progress.StageBar(stage), *options.get("callbacks", [])]  # first: times all the work
    return L.Trainer(accelerator="cpu", devices=1, logger=logger, default_root_dir=run_dir,
                     enable_model_summary=False, **options)


def residual_model(cfg: Mapping, run_dir: Path) -> robots.Robot:
    """The model-based generators' model: the run's robot model (`fdi.datasets.nominal_robot`: the
    URDF's, or identified, or read from a file) perturbed by `residual.nominal` (mass_scale,
    perturbation, seed, friction; see `fdi.sim.nominal_model`)."""
    return nominal_model(nominal_robot(cfg["robot"], run_dir), **cfg["residual"]["nominal"])


def mlp_settings(mlp_cfg: Mapping, seed: int) -> dict:
    """The `conf/mlp` settings as keyword arguments of the MLP trainers."""
    return {"hidden": mlp_cfg["hidden"], "activation": mlp_cfg["activation"], "lr": mlp_cfg["lr"],
            "weight_decay": mlp_cfg["weight_decay"], "batch_size": mlp_cfg["batch_size"],
            "steps": mlp_cfg["max_steps"], "seed": seed}


def train_residual(cfg: Mapping, data: dict[str, Runs], logger: TensorBoardLogger, run_dir: Path) -> ResidualGenerator:
    """The configured residual generator (`conf/residual`), fitted on the fault-free data: the MLP
    and the hybrid's correction by backpropagation on the MLP split, validated on the RBFN's
    fault-free training runs; the model and the observer need no fitting."""
    kind, res = cfg["residual"]["kind"], cfg["residual"]
    if kind == "mlp":
        return train_mlp(cfg, data, logger, run_dir)
    joints, dt = list(cfg["detector"]["joints"]), data["mlp"].dt
    try:
        model = residual_model(cfg, run_dir)
        if kind == "momentum":
            observer = MomentumResidual(joints, model, dt=dt, gain=res["gain"], coulomb_velocity=res["coulomb_velocity"])
        else:
            generator = ModelResidual(joints, model, dt=dt, substeps=res["substeps"],
                                      coulomb_velocity=res["coulomb_velocity"])
    except (TypeError, ValueError) as err:  # e.g. a gain <= 0
        raise ConfigError(f"residual ({kind}): {err}") from err
    if kind == "momentum":
        return with_friction_band(observer, res.get("friction_band") or {}, data)
    if kind == "model":
        return generator
    steps = cfg["mlp"]["max_steps"]
    fit = trainer(cfg, logger, run_dir, "training the hybrid residual's correction", max_steps=steps, max_epochs=1,
                  val_check_interval=min(1000, steps), enable_checkpointing=False, log_every_n_steps=min(50, steps))
    hybrid = train_hybrid_residual(generator, data["mlp"], fit, val=fault_free(data["rbf_train"]),
                                   **mlp_settings(cfg["mlp"], cfg["seed"]))
    fit.save_checkpoint(run_dir / "checkpoints" / "mlp.ckpt")
    return hybrid


def with_friction_band(observer: MomentumResidual, band: Mapping, data: dict[str, Runs]) -> MomentumResidual:
    """The observer with `residual.friction_band` fitted on the fault-free patterns of its split
    (`fdi.residuals.friction.fit_band`), or as it is for mode none."""
    if band.get("mode", "none") == "none":
        return observer
    split = band.get("split")
    if split not in data:
        raise ConfigError(f"residual.friction_band.split: {split!r} is not a split of this run ({sorted(data)})")
    runs = data[split]
    residual = observer.residuals(runs.q, runs.qd, runs.tau)
    residual = residual.masked_fill((runs.labels != 0).unsqueeze(-1), math.nan)  # fault-free time only
    breakaway = band.get("breakaway") or 0.0  # × the model's Coulomb level: what friction can hold
    floor = (breakaway * observer.model.coulomb.abs().amax(-1)[observer.joints]).tolist()
    with config_errors("residual.friction_band: "):
        fitted = fit_band(band["mode"], residual, pattern_speed(runs.qd, columns(observer.joints)),
                          band["velocity"], band.get("quantile", 0.999), rest_floor=floor)
    log.info("friction band (%s, fitted on %s): rest %s, motion %s", fitted.mode, split,
             [round(x, 3) for x in fitted.rest], [round(x, 3) for x in fitted.motion])
    return observer.with_friction_band(fitted)


def fault_free(runs: Runs) -> Runs:
    return runs[runs.fault_class == 0]


def load_cached_mlp(path: Path) -> ResidualMLP:
    """The MLP of a cache entry written by `train_mlp`."""
    saved = torch.load(path, weights_only=True)
    model = ResidualMLP(**saved["hparams"])
    model.load_state_dict(saved["state"])
    return model


def train_mlp(cfg: Mapping, data: dict[str, Runs], logger: TensorBoardLogger, run_dir: Path) -> MLPResidual:
    """The paper's residual generator: backpropagation on the fault-free patterns, validated on the
    RBFN's fault-free training runs; or the same network from the cache (training is deterministic,
    so it is the one training would give)."""
    joints, mlp_cfg = list(cfg["detector"]["joints"]), cfg["mlp"]
    cached = mlp_cache_path(cfg)
    model = None if cached is None else read_cache_entry(cached, load_cached_mlp)
    if model is not None:
        log.info("residual MLP from the cache: %s", cached)
        return MLPResidual(joints, model.eval())
    steps = mlp_cfg["max_steps"]
    fit = trainer(cfg, logger, run_dir, "training the residual MLP", max_steps=steps, max_epochs=1,
                  val_check_interval=min(1000, steps), enable_checkpointing=False, log_every_n_steps=min(50, steps))
    generator = train_mlp_residual(data["mlp"], joints, fit, val=fault_free(data["rbf_train"]),
                                   predict_increment=mlp_cfg["predict_increment"],
                                   **mlp_settings(mlp_cfg, cfg["seed"]))
    fit.save_checkpoint(run_dir / "checkpoints" / "mlp.ckpt")
    if cached is not None:
        buffer = io.BytesIO()
        torch.save({"hparams": dict(generator.mlp.hparams), "state": generator.mlp.state_dict()}, buffer)
        write_atomic(cached, buffer.getvalue())
    return generator


def residual_rms(residual: torch.Tensor, labels: torch.Tensor) -> list[float]:
    """Root mean square of `residual` per joint over the fault-free patterns (label 0) it assesses
    (finite: a dropped sample's are NaN)."""
    free = residual[labels == 0]
    return free[torch.isfinite(free).all(-1)].pow(2).mean(0).sqrt().tolist()


def feature_scale(cfg: Mapping, generator: ResidualGenerator, train: Runs) -> torch.Tensor:
    """What the RBFN inputs [residual, θ̇] are divided by: 1 (`residual.feature_scale: none`, the
    paper's, radii in the inputs' units) or their standard deviation over the fault-free patterns
    of the RBFN's training runs (`std`: radii in standard deviations, the same on every robot)."""
    ones = torch.ones(2 * generator.n_joints, dtype=torch.float64)
    if cfg["residual"]["feature_scale"] == "none":
        return ones
    f = generator.features(train.q, train.qd, train.tau, ones)[train.labels == 0]
    std = f[torch.isfinite(f).all(-1)].std(0)
    return torch.where(std > 0, std, 1.0)


def rbf_radii(cfg: Mapping, generator: ResidualGenerator, scale: torch.Tensor, train: Runs) -> torch.Tensor:
    """diag R × `rbf.radius_scale`, from the radii of the inputs' scaling (`rbf.radii.<feature_scale>`):
    as typed, [residual, velocity] for every joint, or (`auto`) `rbf.auto_radius` × each feature's
    standard deviation on the fault-free patterns of the RBFN's training runs."""
    rbf = cfg["rbf"]
    radii, n = rbf["radii"][cfg["residual"]["feature_scale"]], generator.n_joints
    if radii == "auto":
        x = generator.features(train.q, train.qd, train.tau, scale)[train.labels == 0]
        values = rbf.get("auto_radius", 1.0) * x[torch.isfinite(x).all(-1)].std(0)
        log.info("RBFN radii from the data (%g × feature std): %s", rbf.get("auto_radius", 1.0),
                 [float(f"{r:.4g}") for r in values.tolist()])
    else:
        values = torch.tensor(radii if len(radii) == 2 * n else [radii[0]] * n + [radii[1]] * n, dtype=torch.float64)
    return values * rbf["radius_scale"]


def fit_classifier(cfg: Mapping, generator: ResidualGenerator, feature_scale: torch.Tensor,
                   data: dict[str, Runs], logger: TensorBoardLogger, run_dir: Path) -> RBFClassifier:
    """Centres and closed-form weights by the configured callback on the generator's features;
    SSE on training and test patterns."""
    rbf = cfg["rbf"]
    names = list(data["rbf_train"].fault_names[1:])
    radii = rbf_radii(cfg, generator, feature_scale, data["rbf_train"])
    model = RBFClassifier(radii.tolist(), names, basis=rbf["basis"], bias=rbf["bias"], eval_sets=("train", "test"))
    train = data["rbf_train"]
    if rbf.get("labels", "onset") == "effect":  # targets where the fault shows, not where it is set
        train = replace(train, labels=train.evident_labels())
    dm = RBFDataModule(lambda q, qd, tau: generator.features(q, qd, tau, feature_scale),
                       train, data["rbf_test"], n_faults=len(names))
    callback = CALLBACKS[rbf["method"]](**rbf_options(rbf))
    fit = trainer(cfg, logger, run_dir, f"selecting the RBFN centres ({rbf['method']})", max_epochs=1,
                  callbacks=[callback], num_sanity_val_steps=0, enable_checkpointing=False, limit_val_batches=0,
                  log_every_n_steps=1)
    try:
        with warnings.catch_warnings():  # the head is solved in closed form: no optimizer, by design
            warnings.filterwarnings("ignore", message=".*configure_optimizers.* returned `None`")
            fit.fit(model, datamodule=dm)
    except (ValueError, TypeError) as err:  # e.g. more centres asked than there are patterns
        raise ConfigError(f"rbf ({rbf['method']}): {err}") from err
    fit.save_checkpoint(run_dir / "checkpoints" / "rbf.ckpt")
    fit.test(model, datamodule=dm, verbose=False)
    return model


def evaluate(detector: Detector, classifier: RBFClassifier, test: Runs) -> tuple[dict, torch.Tensor, torch.Tensor]:
    """Metrics of the detector on the test runs, with its scores and alarms per run."""
    detection = detector.detect(test.q, test.qd, test.tau)
    scores, alarms = detection.scores, detection.held_alarms()
    outcome = run_metrics(alarms, test.labels, n_faults=len(detector.faults), n_alarms=len(detector.alarm_names))
    sse = {name: classifier.sse[name] for name in ("train", "test")}
    metrics = {
        "n_centers": classifier.rbfn.n_centers,
        **{f"sse_{name}": s.tolist() for name, s in sse.items()},
        **{f"sse_{name}_mean": (s / classifier.count[name]).tolist() for name, s in sse.items()},
        **{f"{name}_patterns": classifier.count[name] for name in sse},
        **outcome.as_dict(),
        "faults": detector.faults,
    }
    return metrics, scores, alarms


def split_metrics(detector: Detector, runs: Runs) -> dict:
    """`fdi.evaluate.metrics.operation_metrics` of the detector on a split's runs, counting the faults
    that change the motion by more than three times the velocity noise (`Runs.noise_relative_change`;
    the counts with any change, `MOTION_CHANGE`, beside them; delays also from where the fault
    has changed the motion by that much), with the runs' length and the
    generator's fault-free residual rms per joint (before any fault's onset)."""
    detection = detector.detect(runs.q, runs.qd, runs.tau)
    alarms, threshold = detection.held_alarms(), runs.noise_relative_change()
    metrics = operation_metrics(alarms, runs.labels, runs.dt, n_catalogue=runs.n_catalogue, scores=detection.scores,
                                changed=runs.changes_motion(threshold), evident=runs.evident_labels(threshold)).as_dict()
    any_change = operation_metrics(alarms, runs.labels, runs.dt, n_catalogue=runs.n_catalogue,
                                   changed=runs.changes_motion()).as_dict()
    residual = detector.residual.residuals(runs.q, runs.qd, runs.tau)
    return {**metrics, "motion_change_threshold": threshold,
            "any_change": {k: any_change[k] for k in ("catalogue_runs", "missed_any", "missed_any_rate", "unknown_runs",
                                                      "unknown_detected", "unknown_detection_rate")},
            "patterns_per_run": runs.intervals, "residual_rms_fault_free": residual_rms(residual, runs.labels)}


def calibrated(detector: Detector, runs: Runs, options: Mapping) -> tuple[Detector, Calibration]:
    """The detector with the thresholds `fdi.evaluate.calibrate` sets on the fault-free time of
    `runs` (every run before its fault's onset, all of a fault-free run), the configured threshold
    as the lowest decision threshold, `false_alarm_rate` a share of all the runs."""
    detection = detector.detect(runs.q, runs.qd, runs.tau)
    faulty = (runs.labels != 0).unsqueeze(-1)  # a fault acts: not fault-free time, skipped like a NaN
    novelty = detection.novelty.masked_fill(faulty, math.nan)
    scores = evident_scores(detection.scores, detection.novelty, detector.residual_gate).masked_fill(faulty, math.nan)
    result = calibrate(scores, novelty, detector.n_consecutive, false_alarm_rate=options["false_alarm_rate"],
                       floor=detector.threshold, unknown_margin=options.get("unknown_margin"),
                       unknown_consecutive=detector.unknown_consecutive)
    if not result.met:
        log.warning("calibration: the fault-free validation runs sustain scores of %.3g: no threshold below 1 "
                    "keeps %.3g of them free of false alarms", result.score_level, result.false_alarm_rate)
    spec = replace(detector.spec, threshold=result.threshold, unknown_threshold=result.unknown_threshold)
    return Detector(detector.residual, detector.rbfn, detector.feature_scale, spec, config=detector.config), result


# --------------------------------------------------------------------------------- run
def run(cfg: Mapping, run_dir: str | os.PathLike) -> dict:
    """The whole experiment for a composed, resolved config (plain dicts); returns the metrics."""
    started = time.perf_counter()
    check_robot(cfg)
    cfg = experiment_config(cfg)  # a URDF's derived settings; a bundled robot's config as it is
    check_config(cfg)
    run_dir = Path(run_dir)
    log_dir = Path((cfg.get("logger") or {}).get("dir") or run_dir / "tensorboard")  # a sweep's: one tree
    claim_run_dir(run_dir, log_dir)
    write_json(run_dir / CONFIG_FILE, cfg)
    if cfg.get("threads"):
        torch.set_num_threads(cfg["threads"])

    identification = identify_nominal(cfg["robot"], run_dir, cfg["seed"])  # robot.nominal.identify
    data = simulate_splits(cfg, run_dir)
    test = data["rbf_test"]
    logger = FinalHParamsLogger(log_dir, name="", version="", default_hp_metric=False)
    generator = train_residual(cfg, data, logger, run_dir)
    scale = feature_scale(cfg, generator, data["rbf_train"])
    classifier = fit_classifier(cfg, generator, scale, data, logger, run_dir)
    spec = DetectorSpec(robot=cfg["robot"]["name"], dof=test.q.shape[-1], joints=generator.joints, dt=test.dt,
                        faults=test.fault_names[1:], n_consecutive=cfg["detector"]["n_consecutive"],
                        threshold=cfg["detector"]["threshold"], joint_names=test.joint_names,
                        residual_gate=cfg["detector"].get("residual_gate"),
                        unknown_consecutive=cfg["detector"].get("unknown_consecutive"))
    detector = Detector(generator, classifier.rbfn, scale, spec, config=cfg)
    validation = (cfg.get("evaluation") or {}).get("validation")
    calibration = None
    if (cfg["detector"].get("calibration") or {}).get("enabled"):
        with progress.stage(f"calibrating the thresholds on {validation}"):
            detector, calibration = calibrated(detector, data[validation], cfg["detector"]["calibration"])

    with progress.stage("evaluating the detector on the test runs"):
        metrics, scores, alarms = evaluate(detector, classifier, test)
        for name in evaluation_splits(cfg):
            metrics["validation" if name == validation else name] = {"split": name, **split_metrics(detector, data[name])}
    if calibration is not None:
        metrics["calibration"] = calibration.as_dict()
    residual = generator.residuals(test.q, test.qd, test.tau)
    metrics["residual_rms_fault_free_test"] = residual_rms(residual, test.labels)
    if identification is not None:
        metrics["nominal_identification"] = identification
    metrics["wall_time_s"] = time.perf_counter() - started
    figures = run_figures(detector, test, residual, scores, alarms, cfg["rbf"]["method"])
    plots.save_figures(figures, run_dir / "figures")
    for name, fig in figures.items():
        logger.experiment.add_figure(f"figures/{name}", fig, close=False)
    scalars = scalar_metrics(metrics)
    logger.log_metrics(scalars, step=0)
    logger.log_hyperparams(flatten(cfg), metrics=scalars)
    logger.finalize("success")
    detector.save(run_dir / "detector.pt")
    write_json(run_dir / METRICS_FILE, metrics)  # last: marks the run finished
    return metrics


def run_figures(detector: Detector, test: Runs, residual: torch.Tensor, scores: torch.Tensor,
                alarms: torch.Tensor, method: str) -> dict:
    """The paper's figures on the first test trajectory: residuals under fault 1 (Fig. 8), the RBFN
    outputs and alarms under each fault and then without (Figs. 9-10, 12-13, runs laid end to end),
    measured and predicted velocities without fault (Fig. 11)."""
    classes = test.fault_class.tolist()
    first = {k: classes.index(k) for k in sorted(set(classes))}
    order = [first[k] for k in first if k] + ([first[0]] if 0 in first else [])
    measured = test.qd[:, 1:, detector.joints]
    faulty, healthy = order[0], first.get(0, order[0])
    kind = detector.residual.kind

    def chain(x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x[i] for i in order])

    figures = {
        "residuals": plots.joint_figure({"residual": residual[faulty]},
                                        "residual (N·m)" if kind == "momentum" else "residual (rad/s)",
                                        f"Residuals, test run {faulty} ({test.fault_names[classes[faulty]]})",
                                        labels=test.labels[faulty]),
        f"outputs_{method}": plots.detection_figure(
            chain(scores), chain(alarms), detector.faults, detector.threshold, labels=chain(test.labels),
            title=f"RBFN ({method}) outputs, test runs {order} end to end"),
    }
    if kind != "momentum":  # velocity residuals: measured − residual is the generator's prediction
        figures["velocities"] = plots.joint_figure(
            {"measured": measured[healthy], kind: (measured - residual)[healthy]}, "joint velocity (rad/s)",
            f"Measured and {kind}-predicted velocities, fault-free test run {healthy}")
    return figures


def scalar_metrics(metrics: Mapping) -> dict[str, float]:
    """The metrics TensorBoard's HParams tab can show: numbers, and lists as one entry per output."""
    out = {}
    for key, value in metrics.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            out[f"metrics/{key}"] = float(value)
        elif isinstance(value, list) and all(isinstance(v, float) for v in value):
            out.update({f"metrics/{key}_{i + 1}": float(v) for i, v in enumerate(value)})
    return out


def flatten(cfg: Mapping, prefix: str = "") -> dict[str, object]:
    """Nested config as {"a.b.c": value} with scalar values (lists as strings), for TensorBoard."""
    out: dict[str, object] = {}
    for key, value in cfg.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value if isinstance(value, (int, float, str, bool)) else str(value)
    return out
