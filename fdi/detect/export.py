"""`Detector.export`: the monitor's step as an ONNX program, run by onnxruntime without fdi or
Python (e.g. embedded in a C++ control loop).

The program is one stateless step function; the monitor's state is its explicit input and output:

    (state, q, qd, tau) -> (next_state, code, scores)

state, next_state: float64 `(S,)`; q, qd, tau: float64 `(dof,)`, one sample of all joints; code:
int64 scalar, `Monitor.step`'s code (0 none, k = alarm_names[k−1], −1 not assessed; step 0 gives
0); scores: float64 `(K,)`, the RBFN outputs (NaN where not assessed). Start from the reset state
(metadata `fdi.reset_state`) and feed each next_state back. State layout: [started, the rule's run
lengths (the K outputs', then with the unknown-fault rule the monitored joints'), the generator's
state (`fdi.residuals.traced`)].

The step is torch ops traced by `torch.onnx.export(..., dynamo=True)`: the generator's step, then
the head and rule of `detect` on a batch of one pattern (`pattern_scores`, and `fdi.detect.rule`'s
`evident_scores`, `step_run_lengths`, `choose_alarm`), so the arithmetic is the batched path's.
Metadata (`metadata_props`, every value JSON): `fdi.format`, `fdi.version`, `fdi.reset_state`,
`fdi.residual`, the spec's fields (`fdi.robot`, `fdi.dof`, `fdi.joints`, `fdi.joint_names`,
`fdi.dt`, `fdi.faults`, `fdi.n_consecutive`, `fdi.threshold`, `fdi.unknown_threshold`,
`fdi.residual_gate`, `fdi.unknown_consecutive`), `fdi.alarm_names` and `fdi.not_assessed`.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import nn

from fdi.detect.folded import fold_rbfn, pattern_scores
from fdi.detect.rule import NOT_ASSESSED, choose_alarm, evident_scores, step_run_lengths
from fdi.files import write_atomic
from fdi.residuals.base import DTYPE
from fdi.residuals.traced import generator_step
from fdi.robots.traced import float64

if TYPE_CHECKING:
    from fdi.detect.detector import Detector

FORMAT, VERSION = "fdi-monitor-onnx", 1
INPUTS, OUTPUTS = ["state", "q", "qd", "tau"], ["next_state", "code", "scores"]


class ExportedStep(nn.Module):
    """One sample of a detector's monitor as torch ops on an explicit state (module docstring)."""

    def __init__(self, detector: Detector) -> None:
        super().__init__()
        spec = detector.spec
        self.fm = detector.residual.feature_map(detector.feature_scale)
        self.head = fold_rbfn(self.fm, detector.rbfn)
        self.generator = generator_step(detector.residual)
        self.faults, self.n_consecutive, self.unknown_consecutive = len(spec.faults), spec.n_consecutive, \
            spec.unknown_consecutive
        # float64 0-d tensors, so that the exporter keeps them in float64 (fdi.robots.traced)
        self.threshold, self.unknown_threshold, self.residual_gate = (
            None if x is None else float64(x) for x in (spec.threshold, spec.unknown_threshold, spec.residual_gate))
        self.runs = self.faults + (0 if spec.unknown_threshold is None else len(spec.joints))
        self.reset_state = [0.0] * (1 + self.runs) + self.generator.reset_state

    def forward(self, state: torch.Tensor, q: torch.Tensor, qd: torch.Tensor,
                tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        K, R = self.faults, self.runs
        started, runs = state[0] > 0.5, state[1:1 + R]
        generator_state, V, ok = self.generator(state[1 + R:], q, qd, tau)
        assessable = (started & ok & torch.isfinite(V).all()).reshape(1)
        scores, novelty = pattern_scores(self.fm, self.head, V[None], assessable)
        assessed = torch.isfinite(scores).all()
        evident = evident_scores(scores, novelty, self.residual_gate)
        outputs = torch.where(assessed, step_run_lengths(runs[None, :K], evident, self.threshold)[0], runs[:K])
        code = choose_alarm(outputs[None], scores, self.n_consecutive)[0]
        if self.unknown_threshold is not None:
            joints = torch.where(assessed, step_run_lengths(runs[None, K:], novelty, self.unknown_threshold)[0],
                                 runs[K:])
            unknown = choose_alarm(joints[None], novelty, self.unknown_consecutive)[0]
            code = torch.where((code == 0) & (unknown > 0), unknown + K, code)
            outputs = torch.cat([outputs, joints])
        code = torch.where(started, torch.where(assessed, code, NOT_ASSESSED), 0)
        return torch.cat([torch.ones(1, dtype=DTYPE), outputs, generator_state]), code, scores[0]


def metadata(detector: Detector, reset_state: list[float]) -> dict[str, str]:
    """The program's `metadata_props`: name → JSON text."""
    fields = {"format": FORMAT, "version": VERSION, "reset_state": reset_state, "residual": detector.residual.kind,
              **detector.spec.to_dict(), "alarm_names": detector.alarm_names, "not_assessed": NOT_ASSESSED}
    return {f"fdi.{name}": json.dumps(value) for name, value in fields.items()}


def export_onnx(detector: Detector, path: Path) -> Path:
    """Write `detector`'s monitor step to `path` as ONNX (atomically); ValueError for a detector
    whose generator has no exportable step, ImportError naming the extra if onnx is missing."""
    step = ExportedStep(detector).eval()  # refuses an unexportable generator before any import
    try:
        import onnx
        import onnxscript  # noqa: F401  (the dynamo exporter's translation needs it)
    except ImportError as err:
        raise ImportError(f"Detector.export to ONNX needs the packages of fdi's 'deploy' extra (onnx, onnxscript, "
                          f"onnxruntime): pip install 'fdi[deploy]' ({err})") from err
    state = torch.tensor(step.reset_state, dtype=DTYPE)
    q, qd, tau = (torch.zeros(detector.dof, dtype=DTYPE) for _ in range(3))  # distinct: one tensor thrice is one input
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the exporter's notes on its own internals
        program = torch.onnx.export(step, (state, q, qd, tau), dynamo=True, input_names=INPUTS,
                                    output_names=OUTPUTS, verbose=False)
    model = program.model_proto
    for key, value in metadata(detector, step.reset_state).items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=key, value=value))
    return write_atomic(path, model.SerializeToString())
