"""Residual generators built on a nominal model of the arm (`fdi.robots.Robot`): what they share
is the model and how a detector file keeps it.

The file keeps the robot's source (a bundled name or a URDF path), the URDF joints held fixed and
the nominal parameters themselves (mass, com, inertia, armature, friction) as tensors, so a
perturbed or identified model comes back exactly; `from_saved` reloads the URDF for the kinematics.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from fdi import robots
from fdi.residuals.base import DTYPE, ResidualGenerator
from fdi.robots.robot import PARAMETER_SHAPES


def finite_rows(*xs: torch.Tensor) -> torch.Tensor:
    """`(...)` bool: rows (last dimension) where every given tensor is finite."""
    ok = torch.isfinite(xs[0]).all(-1)
    for x in xs[1:]:
        ok &= torch.isfinite(x).all(-1)
    return ok


def zero_nonfinite(x: torch.Tensor, ok: torch.Tensor) -> torch.Tensor:
    """`x` with the rows where `ok` is False set to 0 (the dynamics refuse non-finite states)."""
    return torch.where(ok.unsqueeze(-1), x, torch.zeros((), dtype=x.dtype))


class PhysicsResidual(ResidualGenerator):
    """Base of the model-based generators: `model` is the nominal arm, `source` where it comes from."""

    def __init__(self, joints: Sequence[int], model: robots.Robot, *, source: str | None = None) -> None:
        super().__init__(joints)
        if not isinstance(model, robots.Robot):
            raise TypeError(f"{type(self).__name__}: model must be an fdi.robots.Robot, got {type(model).__name__}")
        if not all(0 <= j < model.dof for j in self.joints):
            raise ValueError(f"{type(self).__name__}: monitored joints {self.joints} are not joints of "
                             f"{model.name} (dof {model.dof})")
        self.model = model if model.dtype == DTYPE else model.to(DTYPE)
        self.source = str(source or (model.name if model.name in robots.BUNDLED else model.source))
        for name, value in self.model.parameters.items():  # saved with the generator
            self.register_buffer(f"nominal_{name}", value.detach().clone(), persistent=True)

    def physics_hparams(self) -> dict:
        return {"source": self.source, "fixed": self.model.fixed_joints}

    @classmethod
    def from_saved(cls, joints: list[int], hparams: dict, state: dict) -> "PhysicsResidual":
        hparams = dict(hparams)
        source, fixed = hparams.pop("source"), hparams.pop("fixed", None)  # files before 'fixed': none
        base = robots.load(source, fixed=fixed)
        model = base.with_parameters(**{name: state[f"nominal_{name}"] for name in PARAMETER_SHAPES})
        generator = cls(joints, model, source=source, **hparams)
        generator.load_state_dict(state)
        return generator.eval()
