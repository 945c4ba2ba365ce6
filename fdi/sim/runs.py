"""`Runs`: a batch of simulated runs with their labels and metadata; saving, loading and caching.

Files are written atomically (a temporary file in the same directory, then `os.replace`), so a
failed or interrupted save leaves the previous file (or none), never half of one. `.pt` files hold
tensors and JSON text only, and load with `torch.load(weights_only=True)`; `.npz` files hold arrays
and JSON text, and load without pickle.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import torch

from fdi.files import write_atomic
from fdi.sim.faults import Fault, fault_from_dict
from fdi.sim.sensors import velocity_noise

FORMAT = "fdi.sim.Runs"
FORMAT_VERSION = 1
# Bump when a code change alters simulated data, so that cached files are not reused.
CACHE_VERSION = 2
DEFAULT_CACHE_DIR = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fdi" / "sim"

# Tensor fields and their shapes: B runs, T sample intervals, n joints.
TENSORS = {"q": "B T+1 n", "qd": "B T+1 n", "q_true": "B T+1 n", "qd_true": "B T+1 n", "q_ref": "B T+1 n",
           "tau": "B T n", "saturated": "B T n", "labels": "B T", "start": "B n", "goal": "B n",
           "delay": "B", "time_offset": "B", "fault_effect": "B"}
# rad/s: a fault whose q̇ stays within this of its fault-free twin's does not change the motion
# (a tenth of a velocity noise σ = 0.01 rad/s, the URDF scenario's; the bundled robots' encoder chains: 2.5e-3-6.7e-3)
MOTION_CHANGE = 1e-3


@dataclass(frozen=True)
class Runs:
    """B closed-loop runs of T sample intervals (T+1 samples) of an n-joint robot.

    q, qd: measured joint positions and velocities (B, T+1, n): noisy, and with `fdi.sim.Sensors`
        quantised, estimated from the encoder, read early (jitter), NaN where a sample was dropped;
        q_true, qd_true: the plant's states; q_ref: the reference positions (B, T+1, n).
    tau: the torques of the intervals (B, T, n), the detectors' measured torque: by default the
        commanded torque tau[:, t] held over interval t, within the torque limits; with a torque
        sensor (`fdi.sim.Sensors`) what it reports of that command (k_scale·lag(command) + bias, see
        `fdi.sim.sensors`), NaN at dropped samples. saturated: (B, T, n) bool, where the controller's
        torque was clipped to the limits.
    labels: (B, T) int64, the fault class acting over interval t (0 = none, k = fault_names[k]).
    faults: per run the `Fault` (sample indices of the simulation, see time_offset) or None.
    start, goal: (B, n) the reference motion's endpoints; delay: (B,) when each run's motion began
        (s, simulation time); time_offset: (B,) int64, the simulation sample of this object's sample
        0 (non-zero for windows cut out of longer runs). Sample k is at simulation time
        (time_offset + k)·dt, i.e. (time_offset + k)·dt − delay into the motion.
    fault_effect: (B,) how much each run's fault changes the motion: the largest |q̇ − q̇ of the same
        run without the fault| (rad/s, noise-free states, any joint) over the samples the fault
        acts on (`fdi.datasets.make_split` computes it from the fault-free twin of the same trajectory,
        when the split has one); 0 for fault-free runs, NaN where not known. Cutting windows keeps it.
    fault_names: ("none", class 1, ...); n_catalogue: classes 1..n_catalogue are the detector's
        fault catalogue, later ones faults outside it ("unknown" to the detector); dt: sample period
        (s); joint_names; settings: everything the runs were simulated with (plain JSON data).
    """

    q: torch.Tensor
    qd: torch.Tensor
    q_true: torch.Tensor
    qd_true: torch.Tensor
    q_ref: torch.Tensor
    tau: torch.Tensor
    saturated: torch.Tensor
    labels: torch.Tensor
    start: torch.Tensor
    goal: torch.Tensor
    delay: torch.Tensor
    time_offset: torch.Tensor
    fault_effect: torch.Tensor
    faults: tuple[Fault | None, ...]
    fault_names: tuple[str, ...]
    n_catalogue: int
    dt: float
    joint_names: tuple[str, ...]
    settings: dict

    def __post_init__(self) -> None:
        B, T1, n = self.q.shape
        dims = {"B": B, "T+1": T1, "T": T1 - 1, "n": n}
        for name, spec in TENSORS.items():
            want = tuple(dims[d] for d in spec.split())
            got = tuple(getattr(self, name).shape)
            if got != want:
                raise ValueError(f"Runs.{name}: expected shape {want} ({spec}), got {got}")
        if len(self.faults) != B:
            raise ValueError(f"Runs.faults: {len(self.faults)} entries for {B} runs")
        if self.fault_names[:1] != ("none",):
            raise ValueError(f"Runs.fault_names must start with 'none', got {self.fault_names}")
        if not 0 <= self.n_catalogue <= len(self.fault_names) - 1:
            raise ValueError(f"Runs.n_catalogue: {self.n_catalogue} is not in 0..{len(self.fault_names) - 1}")
        if len(self.joint_names) != n:
            raise ValueError(f"Runs.joint_names: {len(self.joint_names)} names for {n} joints")
        unknown = sorted({f.name for f in self.faults if f is not None} - set(self.fault_names))
        if unknown:
            raise ValueError(f"Runs.faults: fault class(es) {unknown} not in fault_names {self.fault_names}")

    # ------------------------------------------------------------------ derived per-run metadata
    @property
    def batch(self) -> int:
        return self.q.shape[0]

    @property
    def intervals(self) -> int:
        return self.tau.shape[1]

    @property
    def fault_class(self) -> torch.Tensor:
        """(B,) int64: the class of each run's fault (0 = none)."""
        return torch.tensor([0 if f is None else self.fault_names.index(f.name) for f in self.faults])

    @property
    def onset(self) -> torch.Tensor:
        """(B,) int64: the sample (of this object) from which each run's fault acts; −1 without.
        `windows` never starts a window after an onset, so a fault's onset is >= 0."""
        return torch.tensor([-1 if f is None else f.start - int(o) for f, o in zip(self.faults, self.time_offset)])

    def changes_motion(self, threshold: float = MOTION_CHANGE) -> torch.Tensor:
        """(B,) bool: faulty runs whose fault changes the motion by more than `threshold` rad/s, or
        by an unknown amount (`fault_effect` NaN); False for fault-free runs."""
        effect = self.fault_effect.cpu()
        return (self.fault_class > 0) & ((effect > threshold) | effect.isnan())

    def noise_relative_change(self) -> float:
        """The smallest change of the motion a measurement can show: three times the largest
        velocity noise σ of the runs' sensors (rad/s; `fdi.sim.sensors.velocity_noise`: Noise.qd's,
        or from the encoder for a derived velocity), or MOTION_CHANGE for noise-free runs."""
        sigma = velocity_noise(self.settings.get("noise") or {}, self.settings.get("sensors") or {}, self.dt)
        return max(3.0 * max(sigma, default=0.0), MOTION_CHANGE)

    def evident_labels(self, threshold: float = MOTION_CHANGE) -> torch.Tensor:
        """(B, T) labels from the first interval at whose end a faulty run's noise-free q̇ (any
        joint) differs from its fault-free twin's (the run of the same start, goal and delay without
        fault) by more than `threshold` rad/s, 0 before: what a classifier can tell from the data,
        for faults that begin where they change nothing for a while (a joint at rest held by
        friction, locked at rest). Runs without a twin in this object keep `labels`."""
        labels = self.labels.clone()
        for b, twin in enumerate(self.twins().tolist()):
            if twin >= 0:
                apart = (self.qd_true[b, 1:] - self.qd_true[twin, 1:]).abs().amax(-1) > threshold
                labels[b] = torch.where(apart.cummax(0).values, labels[b], 0)
        return labels

    def twins(self) -> torch.Tensor:
        """(B,) int64: the index of each faulty run's fault-free twin (the first fault-free run of the
        same start, goal and delay), −1 for fault-free runs and faulty runs without one."""
        free = (self.fault_class == 0).nonzero().flatten().tolist()
        twins = torch.full((self.batch,), -1, dtype=torch.int64)
        for b in (self.fault_class > 0).nonzero().flatten().tolist():
            twins[b] = next((f for f in free if torch.equal(self.start[f], self.start[b]) and
                             torch.equal(self.goal[f], self.goal[b]) and bool(self.delay[f] == self.delay[b])), -1)
        return twins

    def __len__(self) -> int:
        return self.batch

    def __repr__(self) -> str:
        return (f"Runs(batch={self.batch}, intervals={self.intervals}, joints={self.q.shape[2]}, dt={self.dt}, "
                f"fault_names={list(self.fault_names)}, saturated={int(self.saturated.sum())})")

    # ------------------------------------------------------------------ slicing and joining
    def __getitem__(self, index) -> "Runs":
        """Runs selected along the batch: an int, slice, list of ints or bool/int tensor."""
        if isinstance(index, int):
            index = [index]
        picked = torch.arange(self.batch)[index]
        if picked.dim() == 0:
            picked = picked[None]
        changes = {name: getattr(self, name)[picked] for name in TENSORS}
        return replace(self, **changes, faults=tuple(self.faults[i] for i in picked.tolist()))

    @staticmethod
    def cat(parts: Sequence["Runs"]) -> "Runs":
        """Runs of several objects with the same robot, dt, length and fault classes, in order."""
        if not parts:
            raise ValueError("Runs.cat: nothing to concatenate")
        first = parts[0]
        for i, p in enumerate(parts[1:], 1):
            for attr in ("fault_names", "n_catalogue", "dt", "joint_names"):
                if getattr(p, attr) != getattr(first, attr):
                    raise ValueError(f"Runs.cat: part {i} has {attr} {getattr(p, attr)!r}, part 0 has "
                                     f"{getattr(first, attr)!r}")
            if p.intervals != first.intervals:
                raise ValueError(f"Runs.cat: part {i} has {p.intervals} sample intervals, part 0 has "
                                 f"{first.intervals}")
        settings = first.settings if all(p.settings == first.settings for p in parts) else \
            {"parts": [p.settings for p in parts]}
        return replace(first, **{name: torch.cat([getattr(p, name) for p in parts]) for name in TENSORS},
                       faults=tuple(f for p in parts for f in p.faults), settings=settings)

    def windows(self, offsets: torch.Tensor | Sequence[int], samples: int) -> "Runs":
        """Each run b cut to its samples offsets[b] .. offsets[b] + samples (`samples` intervals)."""
        offsets = torch.as_tensor(offsets, dtype=torch.int64)
        if offsets.shape != (self.batch,):
            raise ValueError(f"windows: expected {self.batch} offsets, got shape {tuple(offsets.shape)}")
        if samples < 1 or bool((offsets < 0).any()) or bool((offsets + samples > self.intervals).any()):
            raise ValueError(f"windows: offsets {offsets.min().item()}..{offsets.max().item()} + {samples} "
                             f"samples do not fit in {self.intervals} sample intervals")
        onset = self.onset
        late = (onset >= 0) & (offsets > onset)
        if bool(late.any()):
            b = int(late.nonzero()[0])
            raise ValueError(f"windows: run {b}'s window starts at sample {int(offsets[b])}, after its fault "
                             f"onset at sample {int(onset[b])}")
        steps = torch.arange(samples + 1)
        states = offsets[:, None] + steps                    # (B, samples+1)
        changes = {}
        for name, spec in TENSORS.items():
            x = getattr(self, name)
            if spec.startswith("B T+1"):
                changes[name] = x[torch.arange(self.batch)[:, None], states]
            elif spec.startswith("B T"):
                changes[name] = x[torch.arange(self.batch)[:, None], states[:, :-1]]
        changes["time_offset"] = self.time_offset + offsets
        return replace(self, **changes)

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write to `path` (.pt or .npz) atomically; returns the path."""
        path = Path(path)
        suffix = _suffix(path)
        meta = json.dumps(self._meta())
        tensors = {name: getattr(self, name).detach().cpu() for name in TENSORS}
        buffer = io.BytesIO()
        if suffix == ".pt":
            torch.save({"format": FORMAT, "meta": meta, **tensors}, buffer)
        else:
            np.savez(buffer, format=np.array(FORMAT), meta=np.array(meta),
                     **{k: v.numpy() for k, v in tensors.items()})
        return write_atomic(path, buffer.getvalue())

    @staticmethod
    def load(path: str | Path) -> "Runs":
        """Read a file written by `save`; clear errors for other files."""
        path = Path(path)
        suffix = _suffix(path)
        if not path.is_file():
            raise FileNotFoundError(f"no such Runs file: {path}")
        try:
            if suffix == ".pt":
                raw = torch.load(path, weights_only=True)
                data = {k: v for k, v in raw.items()} if isinstance(raw, dict) else {}
            else:
                with np.load(path, allow_pickle=False) as z:
                    data = {k: z[k] for k in z.files}
                data = {k: (str(v) if v.dtype.kind == "U" else torch.from_numpy(v)) for k, v in data.items()}
        except Exception as err:
            raise ValueError(f"{path}: not a readable {suffix} file: {err}") from err
        if data.get("format") != FORMAT:
            raise ValueError(f"{path}: not an fdi.sim.Runs file (format {data.get('format')!r})")
        if "fault_effect" not in data and "meta" in data:  # a file written before fault_effect: not known
            faults = json.loads(data["meta"]).get("faults", [])
            data["fault_effect"] = torch.tensor([0.0 if f is None else math.nan for f in faults], dtype=torch.float64)
        missing = [k for k in ("meta", *TENSORS) if k not in data]
        if missing:
            raise ValueError(f"{path}: missing field(s) {missing}")
        meta = json.loads(data["meta"])
        if meta.get("version") != FORMAT_VERSION:
            raise ValueError(f"{path}: Runs format version {meta.get('version')!r}, this fdi reads {FORMAT_VERSION}")
        try:
            return Runs(**{k: data[k] for k in TENSORS},
                        faults=tuple(None if f is None else fault_from_dict(f) for f in meta["faults"]),
                        fault_names=tuple(meta["fault_names"]),
                        n_catalogue=meta.get("n_catalogue", len(meta["fault_names"]) - 1), dt=meta["dt"],
                        joint_names=tuple(meta["joint_names"]), settings=meta["settings"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: inconsistent Runs file: {err}") from err

    def _meta(self) -> dict:
        return {"version": FORMAT_VERSION, "faults": [None if f is None else f.to_dict() for f in self.faults],
                "fault_names": list(self.fault_names), "n_catalogue": self.n_catalogue, "dt": self.dt,
                "joint_names": list(self.joint_names),
                "settings": self.settings}

    def __eq__(self, other: object) -> bool:
        """Same metadata and bit-identical tensors."""
        if not isinstance(other, Runs):
            return NotImplemented
        return self._meta() == other._meta() and all(
            _same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self) if f.name in TENSORS)


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Same dtype, shape and values, NaN equal to NaN."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    return torch.equal(a, b) or (a.is_floating_point() and bool(((a == b) | (a.isnan() & b.isnan())).all()))


def _suffix(path: Path) -> str:
    if path.suffix not in (".pt", ".npz"):
        raise ValueError(f"{path}: Runs files end in .pt or .npz, got {path.suffix or 'no suffix'!r}")
    return path.suffix


def settings_key(settings: dict, tensors: dict[str, torch.Tensor]) -> str:
    """sha256 of the settings (JSON) and the bytes of the tensors they refer to."""
    h = hashlib.sha256()
    h.update(json.dumps({"cache_version": CACHE_VERSION, **settings}, sort_keys=True).encode())
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(f"{name}:{t.dtype}:{tuple(t.shape)}".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()
