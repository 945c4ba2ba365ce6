"""The number a sweep minimises: Σ weight × term over terms of a job's metrics."""

from __future__ import annotations

from collections.abc import Mapping

from omegaconf import DictConfig, OmegaConf

from fdi.errors import ConfigError, config_errors
from fdi.scalars import finite_number

# Terms an objective may weight: metrics of metrics.json (lists are summed over the outputs) and
# delay_fraction = mean_delay_samples / decisions per test run (test_patterns / test_runs), 1 when
# no fault is detected at all, so that the term is bounded by 1 like the rates.
OBJECTIVE_TERMS = ("false_alarm_rate", "missed_rate", "misisolated_rate", "delay_fraction", "n_centers",
                   "sse_train_mean", "sse_test_mean")


def check_objective(weights: object) -> dict[str, float]:
    """The objective's {term: weight} as plain floats; ConfigError for an unknown term or a weight
    that is not a finite number."""
    if isinstance(weights, DictConfig):
        weights = OmegaConf.to_container(weights, resolve=True)
    if not isinstance(weights, Mapping) or not weights:
        raise ConfigError(f"objective: expected a mapping {{term: weight}} with terms from {OBJECTIVE_TERMS}, "
                          f"got {weights!r}")
    unknown = [name for name in weights if name not in OBJECTIVE_TERMS]
    if unknown:
        raise ConfigError(f"objective.{unknown[0]}: unknown term; choose from {OBJECTIVE_TERMS}")
    with config_errors():
        return {name: finite_number(f"objective.{name}", weight) for name, weight in weights.items()}


VALIDATION_TERMS = {"false_alarm_rate": "false_alarm_rate", "missed_rate": "missed_any_rate",
                    "misisolated_rate": "misisolated_rate"}  # term: its name in operation_metrics


def objective_term(metrics: Mapping, name: str) -> float:
    """One term of the objective from a job's metrics (see OBJECTIVE_TERMS): the detection terms
    from its validation split (metrics["validation"], `operation_metrics`; delay_fraction from the
    median delay) when it has one, else from its test split (the top level)."""
    validation = metrics.get("validation")
    if validation is not None and (name in VALIDATION_TERMS or name == "delay_fraction"):
        if name == "delay_fraction":
            delay = validation["delay_median_samples"]
            return 1.0 if delay is None else delay / validation["patterns_per_run"]
        value = validation[VALIDATION_TERMS[name]]
        return 0.0 if value is None else float(value)  # None: no run of that kind to get wrong
    if name == "delay_fraction":
        delay = metrics["mean_delay_samples"]
        return 1.0 if delay is None else delay * metrics["test_runs"] / metrics["test_patterns"]
    value = metrics[name]
    return float(sum(value)) if isinstance(value, list) else float(value)


def objective(metrics: Mapping, weights: Mapping[str, float]) -> float:
    """Σ weight × term: the value `scripts/train.py` returns to the sweeper, which minimises it."""
    return sum(weight * objective_term(metrics, name) for name, weight in check_objective(weights).items())
