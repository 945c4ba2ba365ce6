"""The paper's residual generator: measured θ̇(t+Δt) minus a `ResidualMLP`'s prediction from
(θ, θ̇, τ) at t, the MLP trained by backpropagation on fault-free patterns.

The trained network is folded once, in float64, into two parts: its hidden layers, with the
input standardisation in the first (`HiddenLayers`, `fold_hidden`), and the feature map
(`fold_features`): the output de-standardisation, the increment (θ̇(t+Δt) = θ̇(t) + Δ), the
residual and the division by `feature_scale` as one affine map f = M·V + m0 of the pattern vector
V = [h, x(t−1), θ̇(t)], h the last hidden layer and x = (θ, θ̇, τ) of the monitored joints. The
batched detector, the `Monitor` and the export all run these constants.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import lightning as L
import numpy as np
import torch
from torch import nn

from fdi.datasets.patterns import MLPDataModule
from fdi.residuals.base import DTYPE, FeatureMap, ResidualGenerator, pattern_inputs
from fdi.residuals.mlp_network import ResidualMLP, fit_on_one_thread
from fdi.sim.runs import Runs

FOLDABLE = ("tanh", "sigmoid", "relu", "silu")  # the activations the folded program implements


def activate_(h: torch.Tensor, activation: str) -> None:
    """Apply the MLP's activation in place."""
    if activation == "tanh":
        h.tanh_()
    elif activation == "sigmoid":
        h.sigmoid_()
    elif activation == "relu":
        h.relu_()
    else:
        nn.functional.silu(h, inplace=True)


def activate_numpy_(h: np.ndarray, activation: str) -> None:
    """`activate_` on a float64 numpy array (the one-sample step's form)."""
    if activation == "tanh":
        np.tanh(h, out=h)
    elif activation == "relu":
        np.maximum(h, 0.0, out=h)
    else:  # sigmoid σ = 1/(1 + e^−h); silu h·σ
        sigmoid = np.reciprocal(1.0 + np.exp(-h))
        if activation == "silu":
            np.multiply(h, sigmoid, out=h)
        else:
            np.copyto(h, sigmoid)


def with_bias(weight: torch.Tensor, bias: torch.Tensor, zero_columns: int = 0) -> np.ndarray:
    """[weight, 0 (zero_columns), bias] in float64 numpy: the layer of an input ending with a 1."""
    zeros = torch.zeros(weight.shape[0], zero_columns, dtype=DTYPE)
    return torch.cat([weight.to(DTYPE), zeros, bias.to(DTYPE)[:, None]], 1).numpy()


NumpyLayers = list[tuple[np.ndarray, np.ndarray, np.ndarray]]  # (weights with bias, input, output)


@dataclass(frozen=True)
class HiddenLayers:
    """An MLP's hidden layers folded in float64 (the first includes the input standardisation): the
    last hidden layer h of inputs x = (θ, θ̇, τ) of the monitored joints, batched in torch (a call)
    or one sample in numpy on preallocated buffers (`numpy_layers`)."""
    activation: str
    weights: tuple[torch.Tensor, ...]
    biases: tuple[torch.Tensor, ...]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """The last hidden layer `(N, H)` on inputs x `(N, 3n)` float64."""
        h = x
        for w, b in zip(self.weights, self.biases):
            h = torch.addmm(b, h, w.T)
            activate_(h, self.activation)
        return h

    def numpy_layers(self, x: np.ndarray, out: np.ndarray) -> NumpyLayers:
        """The layers as numpy products on preallocated buffers, from `x` = [x (3n), entries the
        first layer ignores, 1] to the last hidden layer `out` (H,); `run_numpy_layers` runs them."""
        first = self.weights[0]
        weights = [with_bias(first, self.biases[0], zero_columns=len(x) - 1 - first.shape[1])]
        weights += [with_bias(w, b) for w, b in zip(self.weights[1:], self.biases[1:])]
        inputs = [x] + [np.ones(w.shape[0] + 1) for w in self.weights[:-1]]  # [h_i, 1]
        outputs = [h[:-1] for h in inputs[1:]] + [out]
        return list(zip(weights, inputs, outputs))


def run_numpy_layers(layers: NumpyLayers, activation: str) -> None:
    """Evaluate `HiddenLayers.numpy_layers` in place: each output buffer gets its layer's activation."""
    for weight, x, h in layers:
        np.dot(weight, x, out=h)
        activate_numpy_(h, activation)


def fold_hidden(mlp: nn.Module) -> HiddenLayers:
    """The folded hidden layers of a `ResidualMLP` (any number, any of the activations in `FOLDABLE`)."""
    activation = mlp.hparams.activation
    if activation not in FOLDABLE:
        raise ValueError(f"ResidualMLP activation {activation!r}: the detector supports {FOLDABLE}")
    linears = [m for m in mlp.net if isinstance(m, nn.Linear)][:-1]
    weights = [lin.weight.detach().to(DTYPE) for lin in linears]
    biases = [lin.bias.detach().to(DTYPE) for lin in linears]
    mean, scale = mlp.input_norm.mean.to(DTYPE), mlp.input_norm.scale.to(DTYPE)
    weights[0] = weights[0] / scale
    biases[0] = biases[0] - weights[0] @ mean
    return HiddenLayers(activation, tuple(weights), tuple(biases))


def fold_features(mlp: nn.Module, feature_scale: torch.Tensor, joints: Sequence[int]) -> FeatureMap:
    """The feature map of a `ResidualMLP` on V = [h, x(t−1), θ̇(t)], h of `fold_hidden`: its output
    layer, target de-standardisation, increment, residual and `feature_scale` as one affine map."""
    n = len(joints)
    out = [m for m in mlp.net if isinstance(m, nn.Linear)][-1]
    out_w, out_b = out.weight.detach().to(DTYPE), out.bias.detach().to(DTYPE)
    t_mean, t_scale = mlp.target_norm.mean.to(DTYPE), mlp.target_norm.scale.to(DTYPE)
    fs = torch.as_tensor(feature_scale).to(DTYPE)
    H = out_w.shape[1]
    # residual_i = θ̇(t)_i − [inc·θ̇(t−1)_i + t_scale_i·(W h + b)_i + t_mean_i]; velocity_i = θ̇(t)_i
    M = torch.zeros(2 * n, H + 4 * n, dtype=DTYPE)
    rows = torch.arange(n)
    M[:n, :H] = -t_scale[:, None] * out_w
    if mlp.hparams.predict_increment:
        M[rows, H + n + rows] = -1.0
    M[rows, H + 3 * n + rows] = 1.0
    M[n + rows, H + 3 * n + rows] = 1.0
    m0 = torch.cat([-(t_scale * out_b + t_mean), torch.zeros(n, dtype=DTYPE)])
    return FeatureMap(list(joints), M / fs[:, None], m0 / fs)


class MLPResidual(ResidualGenerator):
    """θ̇(t+Δt) − MLP(θ, θ̇, τ at t) of the monitored joints (Terra & Tinós, eq. 3)."""

    kind = "mlp"

    def __init__(self, joints: Sequence[int], mlp: ResidualMLP | None = None, **mlp_hparams) -> None:
        super().__init__(joints)
        self.mlp = mlp if mlp is not None else ResidualMLP(len(self.joints), **mlp_hparams)
        if self.mlp.n_joints != self.n_joints:
            raise ValueError(f"MLPResidual: an MLP for {self.mlp.n_joints} joints cannot monitor joints {self.joints}")

    def hparams(self) -> dict:
        return dict(self.mlp.hparams)

    def residuals(self, q: torch.Tensor, qd: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        return self.features(q, qd, tau, torch.ones(2 * self.n_joints, dtype=DTYPE))[..., :self.n_joints]

    def feature_map(self, feature_scale: torch.Tensor) -> FeatureMap:
        return fold_features(self.mlp, feature_scale, self.joints)

    def hidden_layers(self) -> HiddenLayers:
        """The MLP's folded hidden layers: they make V's first H entries (the detector's step
        programs run them, the feature map starts after them)."""
        return fold_hidden(self.mlp)

    def pattern_vectors(self, q: torch.Tensor, qd: torch.Tensor,
                        tau: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """V = [h, x(t−1), θ̇(t)] `(N, H + 4n)`, and whether each pattern is assessable `(..., T−1)`."""
        x, qd_next, finite = pattern_inputs(self.joints, q, qd, tau)
        x, qd_next = x.reshape(-1, x.shape[-1]), qd_next.reshape(-1, qd_next.shape[-1])
        return torch.cat([self.hidden_layers()(x), x, qd_next], -1), finite

    def to_dict(self) -> dict:
        return {"kind": self.kind, "joints": self.joints, "hparams": self.hparams(), "state": self.mlp.state_dict()}

    @classmethod
    def from_saved(cls, joints: list[int], hparams: dict, state: dict) -> "MLPResidual":
        dtype = next(v.dtype for v in state.values() if v.is_floating_point())
        mlp = ResidualMLP(**hparams).to(dtype)  # the saved precision, not float32
        mlp.load_state_dict(state)
        return cls(joints, mlp.eval())


def train_mlp_residual(train: Runs, joints: Sequence[int], trainer: L.Trainer, *, val: Runs | None = None,
                       hidden: int | Sequence[int] = 13, activation: str = "tanh", lr: float = 3e-3,
                       weight_decay: float = 0.0, predict_increment: bool = True, batch_size: int = 64,
                       steps: int = 1000, seed: int = 0) -> MLPResidual:
    """Backpropagation on the fault-free patterns of `train` (validated on `val`) by `trainer`."""
    L.seed_everything(seed, workers=True)
    mlp = ResidualMLP(len(joints), hidden=hidden, activation=activation, lr=lr, weight_decay=weight_decay,
                      predict_increment=predict_increment)
    dm = MLPDataModule(train, joints, val=val, batch_size=batch_size, steps=steps, seed=seed)
    mlp.fit_normalization(dm.x, dm.y)
    fit_on_one_thread(trainer, mlp, dm)
    return MLPResidual(joints, mlp.eval())
