"""`Detector`: the trained FDI scheme in one object, saved as `detector.pt`, run on recordings.

A residual generator (`fdi.residuals`; the paper's: measured θ̇(t+Δt) minus an MLP's prediction
from (θ, θ̇, τ) at t) gives one residual per pattern; the RBFN classifies [residual, θ̇] at t+Δt,
divided by `feature_scale`; the N-consecutive rule turns its outputs into alarms. What the
detector is for (robot, joints, dt, faults, rule) is its `DetectorSpec`. The file holds plain
tensors and numbers only (loaded with `weights_only=True`), a format tag and version, and the
configuration of the run that produced it; docs/detector.md describes it.

Indexing: a recording has T samples 0..T−1; pattern i (i = 0..T−2) is the interval from sample i
to sample i+1 and is decided when sample i+1 arrives. `scores` and `alarms` are per pattern
(`(..., T−1)`, aligned with per-interval labels such as `Runs.labels`); `first_alarm` is a *sample*
index: the sample whose arrival raised the first alarm (= first pattern with an alarm + 1), which
is also the step of `Monitor` that first returns a fault.

Non-finite samples: pattern i is *not assessed* when any of θ, θ̇, τ of the monitored joints at
sample i or θ̇ at sample i+1 is NaN or ±inf (or its scores overflow). Its scores are NaN, its alarm
is −1 (`NOT_ASSESSED`), and the rule's run-length counters skip it (no advance, no reset).

Arithmetic: all of it in float64, from constants folded once out of the generator's feature map,
the scaling and the RBFN (`fdi.detect.folded`); `features`, `scores`, `detect`, `Monitor` and the
export share them.
"""

from __future__ import annotations

import io
import os
import pickle
import warnings
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from fdi import residuals
from fdi.detect.fleet import Fleet
from fdi.detect.momentum_step import MomentumStepProgram
from fdi.detect.monitor import Monitor
from fdi.detect.folded import MLPStepProgram, ResidualStepProgram, fold_rbfn, pattern_scores
from fdi.detect.rule import NOT_ASSESSED, decide
from fdi.detect.spec import FIELDS, DetectorSpec
from fdi.files import write_atomic
from fdi.rbf.network import RBFN
from fdi.residuals import MLPResidual, MomentumResidual, ResidualGenerator, ResidualMLP, columns
from fdi.checks import DT_RTOL, as_tensor, check_joint_names, check_sample_period, check_sample_times

FORMAT = "fdi-detector"
VERSION = 2      # a spec and a residual generator of any kind


@dataclass(frozen=True)
class Detection:
    """What `Detector.detect` found in one recording `(T, dof)` or a batch of them `(B, T, dof)`.

    scores: `(..., T−1, n_faults)` RBFN outputs per pattern (NaN where not assessed).
    alarms: `(..., T−1)` int64 per pattern: 0 none, k = `alarm_names[k−1]` declared (the faults,
        then the unknown faults of the unknown-fault rule), −1 not assessed.
    not_assessed: `(..., T−1)` bool, the patterns with alarm −1.
    nonfinite: `(..., T)` bool, the samples holding a NaN/inf value of a monitored joint (θ, θ̇, or
        τ where given).
    first_alarm: index (1..T−1) of the sample whose arrival raised the first alarm, −1 if none:
        an int, or a `(B,)` int64 tensor for a batch; alarms[..., first_alarm − 1] is the first
        alarm > 0, and `Monitor.step` on sample first_alarm is the first step returning a fault.
    fault: the name of that first declared fault, or None; a list for a batch.
    novelty: `(..., T−1, n)` |residual input| per monitored joint (feature units; NaN where not
        assessed), what the unknown-fault rule thresholds.
    """

    scores: torch.Tensor
    alarms: torch.Tensor
    not_assessed: torch.Tensor
    nonfinite: torch.Tensor
    first_alarm: int | torch.Tensor
    fault: str | None | list[str | None]
    faults: tuple[str, ...]
    dt: float
    novelty: torch.Tensor | None = None
    alarm_names: tuple[str, ...] = ()

    def held_alarms(self) -> torch.Tensor:
        """`alarms` with each not-assessed pattern given the previous pattern's decision (0 before
        any), i.e. in 0..n_faults, e.g. for `fdi.evaluate.metrics.run_metrics`."""
        assessed = self.alarms != NOT_ASSESSED
        t = torch.arange(self.alarms.shape[-1])
        last = torch.where(assessed, t, -1).cummax(-1).values
        held = self.alarms.gather(-1, last.clamp_min(0))
        return torch.where(last >= 0, held, 0)


class Detector(nn.Module):
    """Residual generator + RBFN + decision rule for one robot, sample period and fault catalogue.

    residual: a `fdi.residuals.ResidualGenerator` (the paper's: `MLPResidual`); feature_scale: the RBFN inputs [residual, θ̇] are divided by it;
    spec: a `DetectorSpec`, or its fields as keywords (robot, dof, joints, dt, faults,
    n_consecutive, threshold, joint_names); config: the run's configuration, kept in the file.
    """

    def __init__(self, residual: ResidualGenerator, rbfn: RBFN, feature_scale: torch.Tensor,
                 spec: DetectorSpec | None = None, *, config: dict | None = None, **fields) -> None:
        super().__init__()
        self.spec = spec if spec is not None else DetectorSpec(**fields)
        if spec is not None and fields:
            raise TypeError(f"Detector: give a spec or its fields, not both ({sorted(fields)})")
        n = len(self.spec.joints)
        if residual.joints != list(self.spec.joints) or rbfn.n_inputs != 2 * n:
            raise ValueError(f"Detector: {n} monitored joints {list(self.spec.joints)} need a residual generator "
                             f"for those joints and an RBFN with {2 * n} inputs; got joints {residual.joints} "
                             f"and {rbfn.n_inputs} inputs")
        if rbfn.n_outputs != len(self.spec.faults):
            raise ValueError(f"Detector: {len(self.spec.faults)} fault names for an RBFN with {rbfn.n_outputs} outputs")
        feature_scale = torch.as_tensor(feature_scale, dtype=rbfn.radii.dtype).clone()
        if feature_scale.shape != (2 * n,) or not bool((feature_scale > 0).all()) \
                or not bool(torch.isfinite(feature_scale).all()):
            raise ValueError(f"Detector: feature_scale must be {2 * n} finite values > 0, "
                             f"got {feature_scale.tolist()}")
        self.residual, self.rbfn = residual, rbfn
        self.register_buffer("feature_scale", feature_scale)
        self.config = config or {}

    def __getattr__(self, name: str):
        if name in FIELDS:  # the spec's fields, as lists where they are sequences
            value = getattr(self.spec, name)
            return list(value) if isinstance(value, tuple) else value
        return super().__getattr__(name)

    @property
    def mlp(self) -> ResidualMLP:
        """The residual MLP of the paper's generator (AttributeError for other generators)."""
        if not isinstance(self.residual, MLPResidual):
            raise AttributeError(f"a detector with a {self.residual.kind!r} residual generator has no MLP")
        return self.residual.mlp

    def extra_repr(self) -> str:
        return ", ".join(f"{name}={getattr(self, name)!r}" for name in FIELDS if name != "joint_names")

    # ----------------------------------------------------------------------------- batched
    def _inputs(self, q: object, qd: object, tau: object) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """q, qd `(..., T, dof)` and tau `(..., T or T−1, dof)` as float64 tensors; clear errors."""
        named = {name: as_tensor(name, x).detach().to("cpu", torch.float64)
                 for name, x in (("q", q), ("qd", qd), ("tau", tau))}
        for name, x in named.items():
            if x.dim() < 2:
                raise ValueError(f"{name}: expected (T, dof) or (B, T, dof) samples, got shape {tuple(x.shape)}")
            if x.shape[-1] != self.dof:
                diff = x.shape[-1] - self.dof
                raise ValueError(f"{name}: {x.shape[-1]} joints (last dimension of shape {tuple(x.shape)}), "
                                 f"but the detector ({self.robot}) has dof = {self.dof}: {abs(diff)} "
                                 f"{'more' if diff > 0 else 'fewer'}")
        q, qd, tau = named.values()
        if q.shape != qd.shape:
            raise ValueError(f"q and qd must have the same shape, got {tuple(q.shape)} and {tuple(qd.shape)}")
        T = q.shape[-2]
        if tau.shape[:-2] != q.shape[:-2] or tau.shape[-2] not in (T, T - 1):
            raise ValueError(f"tau: expected shape {(*q.shape[:-2], T, self.dof)} or "
                             f"{(*q.shape[:-2], T - 1, self.dof)} for q of shape {tuple(q.shape)}, "
                             f"got {tuple(tau.shape)}")
        if T < 2:
            raise ValueError(f"recording too short: {T} sample(s); the detector needs at least 2 "
                             "(each pattern is a pair of consecutive samples)")
        return q, qd, tau

    def features(self, q: object, qd: object, tau: object) -> torch.Tensor:
        """RBFN inputs `(..., T−1, 2j)` float64: [residual, θ̇] at samples 1..T−1 divided by
        `feature_scale`, from states `(..., T, dof)` and torques `(..., T or T−1, dof)` (torque t is
        held over the interval from sample t). Rows of patterns with a non-finite input are NaN."""
        return self.residual.features(*self._inputs(q, qd, tau), self.feature_scale)

    def scores(self, q: object, qd: object, tau: object) -> torch.Tensor:
        """RBFN outputs `(..., T−1, n_faults)` float64; NaN rows where not assessed."""
        return self._evaluate(*self._inputs(q, qd, tau))[0]

    def _evaluate(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Scores `(..., T−1, K)` and novelty `(..., T−1, n)` (|residual input|), NaN where not assessed."""
        fm = self.residual.feature_map(self.feature_scale)
        V, finite = self.residual.pattern_vectors(q, qd, tau)
        return pattern_scores(fm, fold_rbfn(fm, self.rbfn), V, finite)

    def alarms(self, scores: torch.Tensor, novelty: torch.Tensor | None = None) -> torch.Tensor:
        """The decision rule on scores `(..., T, n_faults)` (and, with the unknown-fault rule or the
        residual gate, the novelty `(..., T, n)` of `detect`): 0 = none, k = `alarm_names[k − 1]`
        declared, −1 where a score row is not finite (not assessed; the run lengths skip it)."""
        return decide(scores, self.n_consecutive, self.threshold, valid=torch.isfinite(scores).all(-1),
                      novelty=novelty, unknown_threshold=self.unknown_threshold, residual_gate=self.residual_gate,
                      unknown_consecutive=self.unknown_consecutive)

    @property
    def alarm_names(self) -> list[str]:
        """The name of every alarm code k >= 1 (index k − 1): the faults, then (with the
        unknown-fault rule) `unknown_joint<j>` for each monitored joint j."""
        return list(self.spec.alarm_names)

    def detect(self, q: object, qd: object, tau: object, *, t: object | None = None,
               dt: float | None = None, joint_names: Sequence[str] | None = None,
               dt_rtol: float = DT_RTOL) -> Detection:
        """Run the detector on a recording: q, qd `(T, dof)` or `(B, T, dof)` (numpy or torch),
        tau `(…, T or T−1, dof)`, sampled at `self.dt`.

        Optional checks: `t` the sample times (s) `(T,)` or `(B, T)`, `dt` the recording's sample
        period, `joint_names` the recording's joint order; each must match the detector (periods
        within `dt_rtol`, relative) or ValueError says by how much. Warns when the recording has
        fewer patterns than the rule's N (no alarm is possible).
        """
        q, qd, tau = self._inputs(q, qd, tau)
        if q.dim() > 3:
            raise ValueError(f"q: expected (T, dof) or (B, T, dof), got shape {tuple(q.shape)}")
        self.check_recording(t=t, dt=dt, joint_names=joint_names, samples=q.shape[-2], dt_rtol=dt_rtol)
        if q.shape[-2] - 1 < self.n_consecutive:
            warnings.warn(f"recording has {q.shape[-2] - 1} pattern(s), fewer than the "
                          f"{self.n_consecutive} consecutive outputs the rule needs: no alarm is possible",
                          RuntimeWarning, stacklevel=2)
        s, novelty = self._evaluate(q, qd, tau)
        alarms = self.alarms(s, novelty)
        nonfinite = _nonfinite_samples(self.joints, q, qd, tau)
        fired = alarms > 0
        first = torch.where(fired.any(-1), fired.int().argmax(-1) + 1, -1)
        codes = alarms.gather(-1, (first - 1).clamp_min(0).unsqueeze(-1)).squeeze(-1)
        names = [self.alarm_names[k - 1] if f > 0 else None for f, k in zip(first.reshape(-1).tolist(),
                                                                       codes.reshape(-1).tolist())]
        batched = q.dim() == 3
        return Detection(scores=s, alarms=alarms, not_assessed=alarms == NOT_ASSESSED, nonfinite=nonfinite,
                         first_alarm=first if batched else int(first), fault=names if batched else names[0],
                         faults=tuple(self.faults), dt=self.dt, novelty=novelty,
                         alarm_names=tuple(self.alarm_names))

    def check_recording(self, *, t: object | None = None, dt: float | None = None,
                        joint_names: Sequence[str] | None = None, samples: int | None = None,
                        dt_rtol: float = DT_RTOL) -> None:
        """Raise ValueError if a recording's sample times / period / joint order do not match."""
        if dt is not None:
            check_sample_period("recording dt", dt, self.dt, dt_rtol)
        if t is not None:
            times = as_tensor("t", t).detach().to("cpu", torch.float64)
            if samples is not None and (times.dim() not in (1, 2) or times.shape[-1] != samples):
                raise ValueError(f"t: expected {samples} sample times, shape ({samples},) or (B, {samples}), "
                                 f"got {tuple(times.shape)}")
            check_sample_times("t", times, self.dt, dt_rtol)
        if joint_names is not None:
            self._check_joint_names(list(joint_names))

    def _check_joint_names(self, names: list[str]) -> None:
        if len(names) != self.dof:
            raise ValueError(f"joint_names: {len(names)} names for a detector with dof = {self.dof}: {names}")
        if self.joint_names is None:
            warnings.warn(f"the detector stores no joint names, so the recording's joint order {names} "
                          "cannot be checked", RuntimeWarning, stacklevel=3)
            return
        check_joint_names(names, self.joint_names, "the detector")

    # ----------------------------------------------------------------------------- streaming
    def step_program(self) -> MLPStepProgram | ResidualStepProgram | MomentumStepProgram:
        """A fresh step program (the monitor's constants and buffers) from the current weights: the
        folded `MLPStepProgram` for the MLP generator, the compiled `MomentumStepProgram` for the
        momentum observer, a `ResidualStepProgram` on the generator's stream for the others."""
        fm = self.residual.feature_map(self.feature_scale)
        if isinstance(self.residual, MLPResidual):
            return MLPStepProgram(fm, self.residual.hidden_layers(), fold_rbfn(fm, self.rbfn), self.spec)
        if isinstance(self.residual, MomentumResidual):
            return MomentumStepProgram(self.residual, fm, fold_rbfn(fm, self.rbfn), self.spec)
        return ResidualStepProgram(self.residual.stream(), fm, fold_rbfn(fm, self.rbfn), self.spec)

    def monitor(self, *, dt: float | None = None, joint_names: Sequence[str] | None = None,
                dt_rtol: float = DT_RTOL) -> Monitor:
        """A `Monitor` (one sample per `step`), checking the stream's period and joint order if given.
        It is a snapshot: later changes to this detector's weights do not reach it."""
        self.check_recording(dt=dt, joint_names=joint_names, dt_rtol=dt_rtol)
        return Monitor(self.step_program(), self.alarm_names)

    def fleet(self, arms: int) -> Fleet:
        """A `Fleet` stepping `arms` arms at once, each with the state of its own `Monitor`; a snapshot
        like `monitor()`."""
        return Fleet(self, arms)

    def export(self, path: str | os.PathLike) -> Path:
        """Write the monitor's step as a program that runs without fdi or Python; the format is
        chosen by the suffix: `.onnx`, an ONNX step function for onnxruntime (`fdi.detect.export`;
        needs the `deploy` extra). Written atomically. ValueError for another suffix or a residual
        generator the program cannot represent."""
        path = Path(path)
        if path.suffix != ".onnx":
            raise ValueError(f"export: {path}: the suffix chooses the program's format, and fdi writes ONNX "
                             f"(.onnx), not {path.suffix or 'a file without suffix'!r}")
        from fdi.detect.export import export_onnx  # torch.onnx and onnx load only for an export
        return export_onnx(self, path)

    # ----------------------------------------------------------------------------- file
    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "spec": self.spec.to_dict(),
                "feature_scale": self.feature_scale.cpu(), "residual": self.residual.to_dict(),
                "rbfn": {"radii": self.rbfn.radii.cpu(), "n_outputs": self.rbfn.n_outputs,
                         "basis": self.rbfn.basis, "bias": self.rbfn.bias, "state": self.rbfn.state_dict()},
                "config": self.config}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the detector to `path` atomically (a temp file renamed into place)."""
        buffer = io.BytesIO()
        torch.save(self.to_dict(), buffer)
        return write_atomic(Path(path), buffer.getvalue())

    @classmethod
    def from_dict(cls, data: dict, source: str = "detector") -> "Detector":
        """The detector of a `to_dict` dictionary; ValueError naming the problem for anything else."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"{source}: not an fdi detector file (no format tag {FORMAT!r})")
        if data.get("version") != VERSION:
            raise ValueError(f"{source}: detector format version {data.get('version')!r}; this fdi reads "
                             f"version {VERSION}")
        try:
            spec, generator = DetectorSpec.from_dict(data["spec"]), data["residual"]
            r = data["rbfn"]
            rbfn = RBFN(r["radii"], r["n_outputs"], basis=r["basis"], bias=r["bias"])
            rbfn.load_state_dict(r["state"])
            return cls(residuals.from_dict(generator), rbfn, data["feature_scale"], spec, config=data["config"])
        except KeyError as err:
            raise ValueError(f"{source}: corrupt detector file, field {err} missing") from None
        except (RuntimeError, TypeError, ValueError) as err:
            raise ValueError(f"{source}: corrupt or inconsistent detector file: {err}") from err

    @classmethod
    def load(cls, path: str | os.PathLike, *, robot: str | None = None) -> "Detector":
        """Read a detector written by `save`; clear errors for missing, corrupt or foreign files, and
        if `robot` is given, for a detector of another robot."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"detector file not found: {path}")
        if path.suffix == ".onnx":
            raise ValueError(f"{path}: an exported monitor program (Detector.export), not a detector "
                             "file; run it with onnxruntime")
        if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; its directory comes last
            with open(path, "rb") as f:
                truncated = f.read(4) == b"PK\x03\x04"  # the start of an archive without its end
            raise ValueError(f"{path}: not a detector file: "
                             f"{'truncated (a torch archive cut short)' if truncated else 'not a torch archive'}")
        try:
            data = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError:  # torch's message would advise weights_only=False
            raise ValueError(f"{path}: not a detector file: it holds Python objects, where a detector "
                             "file holds tensors and plain data only") from None
        except Exception as err:
            raise ValueError(f"{path}: cannot read as a detector file ({type(err).__name__}: "
                             f"{str(err).splitlines()[0] if str(err) else ''})") from err
        detector = cls.from_dict(data, str(path))
        if robot is not None and detector.robot != robot:
            raise ValueError(f"{path}: a detector for robot {detector.robot!r}, not {robot!r}")
        return detector


def _nonfinite_samples(joints: list[int], q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
    """`(..., T)` bool: samples with a non-finite monitored θ, θ̇ or (where given) τ."""
    J = columns(joints)
    bad = ~torch.isfinite(q[..., J]).all(-1) | ~torch.isfinite(qd[..., J]).all(-1)
    tau_bad = ~torch.isfinite(tau[..., J]).all(-1)
    bad[..., :tau_bad.shape[-1]] |= tau_bad
    return bad

