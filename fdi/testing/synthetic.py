"""A small self-consistent detector and recordings for it, without the simulator: for tests,
benchmarks and examples of `Detector`, `Monitor` and `fdi detect`.

The "plant" is the detector's own residual MLP: for the monitored joints
θ̇(t+Δt) = MLP(θ, θ̇, τ at t) + noise + (while fault k acts) an offset on joint (k−1) mod n, positive
for the first n faults and negative for the next n; θ(t+Δt) = θ(t) + Δt·θ̇(t) for every joint; the
other joints' θ̇ and every τ are smooth random sinusoids. The residual is therefore the noise plus
the fault offset, and the RBFN (fitted with `fdi.rbf.fit` on features of such runs) can isolate
the faults. The MLP's weights are random (seeded); its normalisation is fitted on random patterns.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from fdi.detect.detector import Detector
from fdi.residuals import MLPResidual, ResidualMLP
from fdi.rbf import RBFN, fit


def synthetic_mlp(n_joints: int, hidden: int | Sequence[int], seed: int = 0,
                  dtype: torch.dtype = torch.float32) -> ResidualMLP:
    """A `ResidualMLP` with seeded random weights, normalisation fitted on random patterns
    (θ ~ N(0, 0.5²), θ̇ ~ N(0, 0.3²), τ ~ N(0, 1), increments ~ N(0, 0.02²))."""
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)  # nn.Linear's initialisation takes the global generator
    mlp = ResidualMLP(n_joints, hidden=hidden).to(dtype)
    std = torch.tensor([0.5] * n_joints + [0.3] * n_joints + [1.0] * n_joints, dtype=dtype)
    x = torch.randn(512, 3 * n_joints, generator=g, dtype=dtype) * std
    qd_next = x[:, n_joints:2 * n_joints] + 0.02 * torch.randn(512, n_joints, generator=g, dtype=dtype)
    mlp.fit_normalization(x, qd_next)
    return mlp.eval()


def synthetic_recording(detector: Detector, faults: Sequence[int], samples: int, *, onset: int = 0,
                        noise: float = 0.01, offset: float = 0.1, seed: int = 0) -> dict[str, torch.Tensor]:
    """Runs of `detector`'s plant, one per entry of `faults` (0 = fault-free, k = fault k from
    interval `onset` on): q, qd `(B, samples, dof)`, tau `(B, samples, dof)` float64, labels
    `(B, samples − 1)` int64 (the class acting over each interval)."""
    g = torch.Generator().manual_seed(seed)
    B, dof, J, n = len(faults), detector.dof, detector.joints, len(detector.joints)
    fault = torch.as_tensor(list(faults), dtype=torch.long)
    t = torch.arange(samples, dtype=torch.float64)[None, :, None] * detector.dt
    wave = lambda amplitude: amplitude * torch.sin(  # noqa: E731
        torch.rand(B, 1, dof, generator=g, dtype=torch.float64) * 6.0 * t
        + torch.rand(B, 1, dof, generator=g, dtype=torch.float64) * 6.28)
    tau, qd = wave(1.0), wave(0.3)
    labels = torch.where(torch.arange(samples - 1) >= onset, fault[:, None], 0)
    shift = torch.zeros(B, samples - 1, n, dtype=torch.float64)
    for k in set(fault.tolist()) - {0}:
        sign = 1.0 if k <= n else -1.0
        shift[..., (k - 1) % n] += sign * offset * (labels == k)
    q = torch.empty(B, samples, dof, dtype=torch.float64)
    q[:, 0] = 0.5 * torch.randn(B, dof, generator=g, dtype=torch.float64)
    qd[:, 0, J] = 0.3 * torch.randn(B, n, generator=g, dtype=torch.float64)
    dtype = detector.mlp.input_norm.mean.dtype
    with torch.no_grad():
        for i in range(samples - 1):
            x = torch.cat([q[:, i, J], qd[:, i, J], tau[:, i, J]], -1)
            predicted = detector.mlp(x.to(dtype)).double()
            qd[:, i + 1, J] = predicted + noise * torch.randn(B, n, generator=g, dtype=torch.float64) + shift[:, i]
            q[:, i + 1] = q[:, i] + detector.dt * qd[:, i]
    return {"q": q, "qd": qd, "tau": tau, "labels": labels}


def synthetic_detector(*, dof: int = 3, joints: Sequence[int] = (0, 2), hidden: int | Sequence[int] = 6,
                       n_faults: int = 2, n_centers: int = 30, dt: float = 0.01, n_consecutive: int = 3,
                       robot: str = "synthetic", noise: float = 0.01, offset: float = 0.1,
                       training_runs: int = 3, samples: int = 60, seed: int = 0,
                       mlp_dtype: torch.dtype = torch.float32, faults: Sequence[str] | None = None,
                       joint_names: Sequence[str] | None = None) -> Detector:
    """A detector whose RBFN is fitted (global ridge, `n_centers` centres drawn from the patterns)
    on `training_runs` runs per class of its own plant (see the module docstring); `faults` names
    the classes (default fault1, fault2, ...), `joint_names` the columns (default: none stored)."""
    if n_faults > 2 * len(joints):
        raise ValueError(f"synthetic_detector: at most {2 * len(joints)} faults for {len(joints)} joints")
    residual = MLPResidual(list(joints), synthetic_mlp(len(joints), hidden, seed, mlp_dtype))
    n = len(joints)
    feature_scale = torch.tensor([noise] * n + [0.3] * n, dtype=torch.float64)
    radii = torch.tensor([2.0] * n + [10.0] * n, dtype=torch.float64)
    faults = list(faults) if faults is not None else [f"fault{k}" for k in range(1, n_faults + 1)]
    unfitted = Detector(residual, RBFN(radii, n_faults), feature_scale, robot=robot, dof=dof, joints=joints,
                        dt=dt, faults=faults, n_consecutive=n_consecutive)
    classes = [c for c in range(n_faults + 1) for _ in range(training_runs)]
    runs = synthetic_recording(unfitted, classes, samples, noise=noise, offset=offset, seed=seed + 1)
    X = unfitted.features(runs["q"], runs["qd"], runs["tau"]).reshape(-1, 2 * n)
    labels = runs["labels"].reshape(-1)
    Y = torch.nn.functional.one_hot(labels, n_faults + 1)[:, 1:].double()
    g = torch.Generator().manual_seed(seed)
    centers = X[torch.randperm(len(X), generator=g)[:n_centers]]
    rbfn = fit(X, Y, radii, method="grr", centers=centers)
    return Detector(residual, rbfn, feature_scale, robot=robot, dof=dof, joints=joints, dt=dt, faults=faults,
                    n_consecutive=n_consecutive, joint_names=joint_names)
