"""The residual generator: an MLP trained by backpropagation on fault-free data.

It maps the monitored joints' (θ(t), θ̇(t), τ(t)) to θ̇(t+Δt), the paper's eq. (3); the residual is
measured − predicted θ̇(t+Δt). Inputs and targets are standardised with statistics fitted on the
training set and kept as buffers. With `predict_increment` the network learns the standardised
change θ̇(t+Δt) − θ̇(t) instead of θ̇(t+Δt) itself: the same function, far better conditioned, since
over one sample the velocity changes little.
"""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import torch
from torch import nn

ACTIVATIONS = {"tanh": nn.Tanh, "sigmoid": nn.Sigmoid, "relu": nn.ReLU, "silu": nn.SiLU}


class Standardizer(nn.Module):
    """z = (x − mean) / scale per feature; `scale` is the training std, floored so constants pass.

    Buffers have the feature count fixed at construction, so a checkpoint loads into a module
    built from hyper-parameters alone.
    """

    def __init__(self, features: int, min_scale: float = 1e-8) -> None:
        super().__init__()
        self.min_scale = min_scale
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("scale", torch.ones(features))
        self.register_buffer("fitted", torch.tensor(False))

    def fit(self, x: torch.Tensor) -> "Standardizer":
        """Fit mean and scale on `x` `(N, features)`; returns self."""
        if x.dim() != 2 or x.shape[1] != self.mean.numel() or x.shape[0] < 2:
            raise ValueError(f"Standardizer.fit: expected (N >= 2, {self.mean.numel()}) data, got {tuple(x.shape)}")
        x = x.to(self.mean)
        self.mean.copy_(x.mean(0))
        self.scale.copy_(x.std(0).clamp_min(self.min_scale))
        self.fitted.fill_(True)
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.scale

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.scale + self.mean


class ResidualMLP(L.LightningModule):
    """MLP (θ, θ̇, τ) → θ̇(t+Δt) of `n_joints` monitored joints; sizes 3n-hidden-n (paper: 6-13-2, 9-29-3)."""

    def __init__(self, n_joints: int, hidden: int | Sequence[int] = 13, activation: str = "tanh",
                 lr: float = 3e-3, weight_decay: float = 0.0, predict_increment: bool = True) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        hidden = [hidden] if isinstance(hidden, int) else list(hidden)
        if n_joints < 1 or not hidden or min(hidden) < 1:
            raise ValueError(f"ResidualMLP needs n_joints >= 1 and hidden sizes >= 1, got {n_joints}, {hidden}")
        self.save_hyperparameters()
        sizes = [3 * n_joints, *hidden]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(a, b), ACTIVATIONS[activation]()]
        self.net = nn.Sequential(*layers, nn.Linear(sizes[-1], n_joints))
        self.input_norm = Standardizer(3 * n_joints)
        self.target_norm = Standardizer(n_joints)
        self.automatic_optimization = False  # see training_step (so no trainer gradient clipping)

    @property
    def n_joints(self) -> int:
        return self.hparams.n_joints

    def _target(self, x: torch.Tensor, qd_next: torch.Tensor) -> torch.Tensor:
        """What the network's output layer regresses (before standardisation)."""
        return qd_next - x[..., self.n_joints:2 * self.n_joints] if self.hparams.predict_increment else qd_next

    def fit_normalization(self, x: torch.Tensor, qd_next: torch.Tensor) -> None:
        """Fit input and target standardisation on training patterns."""
        self.input_norm.fit(x)
        self.target_norm.fit(self._target(x, qd_next))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Predicted θ̇(t+Δt) `(..., n)` from raw inputs `(..., 3n)`."""
        y = self.target_norm.inverse(self.net(self.input_norm(x)))
        return y + x[..., self.n_joints:2 * self.n_joints] if self.hparams.predict_increment else y

    def residual(self, x: torch.Tensor, qd_next: torch.Tensor) -> torch.Tensor:
        """Measured minus predicted θ̇(t+Δt)."""
        return qd_next - self(x)

    def _loss(self, batch: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        x, qd_next = batch
        z = self.net(self.input_norm(x))
        return nn.functional.mse_loss(z, self.target_norm(self._target(x, qd_next)))

    def on_fit_start(self) -> None:
        if not bool(self.input_norm.fitted):
            raise RuntimeError("ResidualMLP: call fit_normalization(x, qd_next) on the training patterns before fit")

    def training_step(self, batch: tuple[torch.Tensor, torch.Tensor], batch_idx: int) -> torch.Tensor:
        """One Adam step, by hand: the steps of Lightning's automatic optimization (zero_grad,
        backward, step; the same arithmetic) without its closure machinery (docs/benchmarks.md, "Main job",
        has what it saved)."""
        loss = self._loss(batch)
        if self._logged_step():  # Lightning's logging costs more than the step: only where it is written
            self.log("mlp/train_loss", loss, on_step=True, on_epoch=False, batch_size=len(batch[0]))
        optimizer = self.optimizers()
        optimizer.zero_grad()
        self.manual_backward(loss)
        optimizer.step()
        return loss

    def _logged_step(self) -> bool:
        """Whether the trainer writes this step's logs (every `log_every_n_steps`; before the
        optimizer step, `global_step` counts the steps done)."""
        every = self.trainer.log_every_n_steps
        return every > 0 and (self.global_step + 1) % every == 0

    def validation_step(self, batch: tuple[torch.Tensor, torch.Tensor], batch_idx: int) -> None:
        x, qd_next = batch
        r = self.residual(x, qd_next)
        n = len(x)
        self.log("mlp/val_loss", self._loss(batch), batch_size=n)
        for j in range(self.n_joints):
            self.log(f"mlp/val_residual_rms_j{j + 1}", r[:, j].pow(2).mean().sqrt(), batch_size=n)

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)


def fit_on_one_thread(trainer: L.Trainer, mlp: ResidualMLP, datamodule: L.LightningDataModule) -> None:
    """`trainer.fit(mlp, datamodule)` with torch on one intra-op thread (restored after): the ops of
    such a network on mini-batches are too small to share, and shared they wait on each other, most
    of all next to a busy core (docs/benchmarks.md); the weights are the same, bit for bit."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        trainer.fit(mlp, datamodule=datamodule)
    finally:
        torch.set_num_threads(threads)
