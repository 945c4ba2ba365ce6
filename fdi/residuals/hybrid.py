"""Hybrid residual: the nominal model's one-step prediction corrected by an MLP that learned, on
fault-free runs, what the model gets wrong (friction near rest, mass and payload mismatch).

    residual = θ̇(t+Δt) − [model prediction + MLP(θ, θ̇, τ at t)] = model residual − MLP(x)

The correction is evaluated in float64 (the trained weights converted, the input and output
standardisation folded in, as `fdi.residuals.mlp_residual` folds the paper's MLP), in the batched residuals
and in the one-sample stream alike.

The physics carries what the model knows everywhere, in and out of the training data's state
space; the network only has to learn a small, smooth correction, so its errors off its data stay
small too. The MLP is trained by backpropagation (Lightning) on the model residual as its target.
"""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import numpy as np
import torch

from fdi import robots
from fdi.datasets.patterns import MLPDataModule
from fdi.residuals.base import DTYPE, pattern_inputs
from fdi.residuals.mlp_residual import HiddenLayers, fold_features, fold_hidden, run_numpy_layers, with_bias
from fdi.residuals.mlp_network import ResidualMLP, fit_on_one_thread
from fdi.residuals.model import ModelResidual, ModelStream
from fdi.sim.plant import COULOMB_VELOCITY
from fdi.sim.runs import Runs


class HybridResidual(ModelResidual):
    """`ModelResidual` minus the learned correction `mlp` (a `ResidualMLP` without the increment)."""

    kind = "hybrid"

    def __init__(self, joints: Sequence[int], model: robots.Robot, *, dt: float, mlp: ResidualMLP | dict,
                 substeps: int = 4, coulomb_velocity: float = COULOMB_VELOCITY, source: str | None = None) -> None:
        super().__init__(joints, model, dt=dt, substeps=substeps, coulomb_velocity=coulomb_velocity, source=source)
        self.mlp = mlp if isinstance(mlp, ResidualMLP) else ResidualMLP(**mlp)
        if self.mlp.n_joints != self.n_joints or self.mlp.hparams.predict_increment:
            raise ValueError(f"HybridResidual: the correction must be an MLP for {self.n_joints} joints without "
                             "predict_increment")

    def hparams(self) -> dict:
        return {**super().hparams(), "mlp": dict(self.mlp.hparams)}

    def model_residuals(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        """The uncorrected model residual (the MLP's training target)."""
        return super().residuals(q, qd, tau)

    def correction_map(self) -> tuple[HiddenLayers, torch.Tensor, torch.Tensor]:
        """The correction MLP folded in float64: its hidden layers, and the output layer (W, b) with
        correction = W·h + b (the negated residual rows of `fold_features`' map)."""
        n = self.n_joints
        fm = fold_features(self.mlp, torch.ones(2 * n, dtype=DTYPE), self.joints)
        return fold_hidden(self.mlp), -fm.M[:n, :fm.M.shape[1] - 4 * n], -fm.m0[:n]

    def residuals(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        x, _, _ = pattern_inputs(self.joints, q, qd, tau)
        hidden, weight, bias = self.correction_map()
        with torch.no_grad():
            h = hidden(torch.nan_to_num(x).reshape(-1, x.shape[-1]))
            correction = torch.addmm(bias, h, weight.T).reshape(*x.shape[:-1], -1)
        return self.model_residuals(q, qd, tau) - correction  # NaN rows stay NaN

    def stream(self) -> "HybridStream":
        return HybridStream(self)


class HybridStream(ModelStream):
    """`ModelStream` with the correction added to the prediction, the MLP in numpy."""

    def __init__(self, generator: HybridResidual) -> None:
        super().__init__(generator)
        hidden, weight, bias = generator.correction_map()
        n, H = generator.n_joints, weight.shape[1]
        self.x = np.ones(3 * n + 1)  # [θ, θ̇, τ of the monitored joints, 1]
        self.hidden = np.ones(H + 1)
        self.layers = hidden.numpy_layers(self.x, self.hidden[:H])
        self.output = with_bias(weight, bias)
        self.activation = hidden.activation

    def expect(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        n, J = self.generator.n_joints, self.joints
        x = self.x
        x[:n], x[n:2 * n], x[2 * n:3 * n] = q[J], qd[J], tau[J]
        run_numpy_layers(self.layers, self.activation)
        return super().expect(q, qd, tau) + self.output @ self.hidden


def train_hybrid_residual(model_residual: ModelResidual, train: Runs, trainer: L.Trainer, *,
                          val: Runs | None = None, hidden: int | Sequence[int] = 13, activation: str = "tanh",
                          lr: float = 3e-3, weight_decay: float = 0.0, batch_size: int = 64, steps: int = 1000,
                          seed: int = 0) -> HybridResidual:
    """Fit the correction MLP on `train`'s fault-free patterns to the model's residual."""
    L.seed_everything(seed, workers=True)
    joints = model_residual.joints
    mlp = ResidualMLP(len(joints), hidden=hidden, activation=activation, lr=lr, weight_decay=weight_decay,
                      predict_increment=False)

    def target(runs: Runs) -> torch.Tensor:
        return model_residual.residuals(runs.q, runs.qd, runs.tau)

    dm = MLPDataModule(train, joints, val=val, batch_size=batch_size, steps=steps, seed=seed, target=target)
    mlp.fit_normalization(dm.x, dm.y)
    fit_on_one_thread(trainer, mlp, dm)
    h = model_residual.hparams()
    return HybridResidual(joints, model_residual.model, dt=h["dt"], mlp=mlp.eval(), substeps=h["substeps"],
                          coulomb_velocity=h["coulomb_velocity"], source=h["source"])
