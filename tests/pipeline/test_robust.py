"""The robust preset through the real configs on tiny two-link scenario data: validation and test
splits evaluated and labelled, thresholds calibrated on the validation split's fault-free time and
recorded in the detector, the unknown-fault rule on."""

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from fdi import Detector, pipeline
from fdi.evaluate.metrics import operation_metrics
from fdi.errors import ConfigError
from fdi.datasets import make_split
from tests.pipeline.test_train import ROOT, TINY

pytestmark = pytest.mark.slow  # trains and evaluates detectors end to end: left out by -m "not slow"

SHORT = {"segments": 2, "duration": [0.2, 0.3], "hold": [0.05, 0.1], "max_displacement": 0.8,
         "min_displacement": 0.3}
TINY_SCENARIO = [f"robot.data.{split}.{key}={value}" for split, n in (("rbf_train", 2), ("scenario_val", 2),
                                                                       ("scenario_test", 1))
                 for key, value in (("trajectories", n), ("samples", 100), ("onset", "[0,90]"))] + \
    [f"++robot.data.{split}.motion.{key}={value}".replace("'", "") for split in ("scenario_val", "scenario_test")
     for key, value in SHORT.items()] + ["robot.data.rbf_train.window=0", "robot.data.mlp.window=0", "robot.data.mlp.samples=100"]


@pytest.fixture(scope="module")
def robust(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("train", overrides=["experiment=robust_twolink", *TINY["twolink"], f"cache_dir={tmp / 'cache'}",
                                          "trainer.enable_progress_bar=false", *TINY_SCENARIO])
    cfg = OmegaConf.to_container(cfg, resolve=True)
    return cfg, tmp / "run", pipeline.run(cfg, tmp / "run")


def test_validation_and_test_splits_are_evaluated_and_labelled(robust):
    cfg, run_dir, metrics = robust
    assert metrics["validation"]["split"] == "scenario_val" and metrics["scenario_test"]["split"] == "scenario_test"
    detector = Detector.load(run_dir / "detector.pt")
    test = make_split(cfg["robot"], "scenario_test", seed=cfg["seed"], cache_dir=f"{cfg['cache_dir']}/sim")
    d = detector.detect(test.q, test.qd, test.tau)
    shows = test.noise_relative_change()  # a fault counts, and its evidence begins, above 3 σ of the velocity noise
    expected = operation_metrics(d.held_alarms(), test.labels, test.dt, n_catalogue=test.n_catalogue, scores=d.scores,
                                 changed=test.changes_motion(shows), evident=test.evident_labels(shows)).as_dict()
    assert expected.items() <= metrics["scenario_test"].items()


def test_thresholds_are_calibrated_on_validation_and_recorded(robust):
    cfg, run_dir, metrics = robust
    detector, calibration = Detector.load(run_dir / "detector.pt"), metrics["calibration"]
    assert detector.threshold == calibration["threshold"] >= cfg["detector"]["threshold"]
    assert detector.unknown_threshold == calibration["unknown_threshold"] > 0
    assert detector.alarm_names == ["locked_joint0", "locked_joint1", "unknown_joint0", "unknown_joint1"]
    # a target of no false alarm on the validation split's fault-free time is met there
    assert calibration["false_alarm_rate"] == 0 and metrics["validation"]["false_alarm_events"] == 0


@pytest.mark.parametrize("override, message", [
    ("detector.calibration.false_alarm_rate=1.0", r"detector.calibration.false_alarm_rate must lie in \[0, 1\)"),
    ("detector.calibration.unknown_margin=0", r"detector.calibration.unknown_margin"),
    ("evaluation.validation=null", r"detector.calibration.enabled needs a validation split"),
    ("evaluation.test=[scenario_nope]", r"evaluation: split 'scenario_nope' is not in robot.data"),
    ("detector.residual_gate=0", r"detector.residual_gate: expected a finite number > 0, got 0")])
def test_bad_calibration_and_evaluation_settings_are_config_errors(override, message):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("train", overrides=["experiment=robust_twolink", override]), resolve=True)
    with pytest.raises(ConfigError, match=message):
        pipeline.check_config(cfg)
