"""`DetectorSpec`: what a detector is for (robot, joints, sample period, faults, decision rule),
checked once and shared by `Detector`, its step program, its file and its export."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from fdi.detect.rule import check_rule
from fdi.checks import finite_number, integer

FIELDS = ("robot", "dof", "joints", "joint_names", "dt", "faults", "n_consecutive", "threshold",
          "unknown_threshold", "residual_gate", "unknown_consecutive")
DEFAULTED = ("unknown_consecutive",)  # absent from a file written before it: N


@dataclass(frozen=True)
class DetectorSpec:
    """robot: a name (a bundled robot's or the run's); dof: joints per sample; joints: the monitored
    ones (0-based, distinct); joint_names: all `dof` names in column order, or None if unknown;
    dt: sample period (s); faults: names of the classifier's outputs; n_consecutive, threshold:
    the rule (a fault is declared after N consecutive outputs above the threshold);
    unknown_threshold: None, or the residual input magnitude (feature units, |residual /
    feature_scale|) above which `unknown_consecutive` consecutive patterns (None: N) declare an
    unknown fault at that joint (`fdi.detect.rule`), named `unknown_names`; residual_gate: None, or
    the residual input magnitude (same units) that some monitored joint must reach for the catalogue
    outputs to count."""

    robot: str
    dof: int
    joints: tuple[int, ...]
    dt: float
    faults: tuple[str, ...]
    n_consecutive: int
    threshold: float = 0.5
    joint_names: tuple[str, ...] | None = None
    unknown_threshold: float | None = None
    residual_gate: float | None = None
    unknown_consecutive: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.robot, str) or not self.robot:
            raise ValueError(f"Detector: robot must be a non-empty name, got {self.robot!r}")
        set_ = object.__setattr__  # frozen: normalise the types once, here
        set_(self, "dof", integer("Detector: dof", self.dof, at_least=1))
        set_(self, "joints", tuple(int(j) for j in self.joints))
        if not all(0 <= j < self.dof for j in self.joints) or len(set(self.joints)) != len(self.joints) \
                or not self.joints:
            raise ValueError(f"Detector: monitored joints {list(self.joints)} must be distinct, in 0..{self.dof - 1}")
        set_(self, "dt", finite_number("Detector: dt", self.dt, above=0.0, unit="s, the sample period"))
        set_(self, "faults", tuple(self.faults))
        if len(set(self.faults)) != len(self.faults) or not all(isinstance(f, str) and f for f in self.faults):
            raise ValueError(f"Detector: fault names must be distinct non-empty strings, got {list(self.faults)}")
        check_rule(self.n_consecutive, self.threshold)
        set_(self, "threshold", float(self.threshold))
        set_(self, "unknown_consecutive", self.n_consecutive if self.unknown_consecutive is None else
             integer("Detector: unknown_consecutive", self.unknown_consecutive, at_least=1))
        if self.unknown_threshold is not None:
            set_(self, "unknown_threshold", finite_number("Detector: unknown_threshold", self.unknown_threshold,
                                                          above=0.0))
        if self.residual_gate is not None:
            set_(self, "residual_gate", finite_number("Detector: residual_gate", self.residual_gate, above=0.0))
        if self.joint_names is not None:
            names = tuple(str(n) for n in self.joint_names)
            if len(names) != self.dof or len(set(names)) != self.dof:
                raise ValueError(f"Detector: joint_names must be {self.dof} distinct names, got {list(names)}")
            set_(self, "joint_names", names)

    @property
    def unknown_names(self) -> tuple[str, ...]:
        """Names of the unknown-fault declarations (codes n_faults + 1 ...): one per monitored
        joint with the unknown-fault rule, none without."""
        return () if self.unknown_threshold is None else tuple(f"unknown_joint{j}" for j in self.joints)

    @property
    def alarm_names(self) -> tuple[str, ...]:
        """The name of every alarm code k >= 1 (index k − 1): the faults, then the unknown ones."""
        return self.faults + self.unknown_names

    def to_dict(self) -> dict:
        """Plain data (lists, numbers, strings) for files and the export's metadata."""
        data = asdict(self)
        data.update(joints=list(self.joints), faults=list(self.faults),
                    joint_names=None if self.joint_names is None else list(self.joint_names))
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "DetectorSpec":
        """The spec of `to_dict`'s dictionary; KeyError naming a missing field."""
        return cls(**{name: data.get(name) if name in DEFAULTED else data[name] for name in FIELDS})

