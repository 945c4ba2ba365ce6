"""Detection: the N-consecutive decision rule, run-level FDI metrics, and the trained detector
(`Detector`, `Detection`, `Monitor`, `Fleet`; imported on first use, since they need lightning)."""

import importlib

from fdi.detect.metrics import OperationMetrics, RunMetrics, operation_metrics, roc_auc, run_metrics
from fdi.detect.rule import NOT_ASSESSED, decide

__all__ = ["Detection", "Detector", "Fleet", "Monitor", "NOT_ASSESSED", "OperationMetrics", "RunMetrics", "decide",
           "operation_metrics", "roc_auc", "run_metrics"]


_LAZY = {"Detector": "detector", "Detection": "detector", "Monitor": "monitor", "Fleet": "fleet"}  # name: module


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"fdi.detect.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'fdi.detect' has no attribute {name!r}")
