import copy

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, RandomSampler, TensorDataset

from fdi.datasets.patterns import Batches, draws_with_replacement
from fdi.residuals import ResidualMLP


def pendulum_patterns(n: int, seed: int, dt: float = 0.01) -> tuple[torch.Tensor, torch.Tensor]:
    """One-step Euler patterns of a damped pendulum: (θ, θ̇, τ) → θ̇ + dt (τ − 9.81 sin θ − 0.5 θ̇)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(n, 3, generator=g) * torch.tensor([6.0, 4.0, 20.0]) - torch.tensor([3.0, 2.0, 10.0])
    theta, theta_d, tau = x.unbind(-1)
    return x, (theta_d + dt * (tau - 9.81 * torch.sin(theta) - 0.5 * theta_d)).unsqueeze(-1)


def train(model: ResidualMLP, x: torch.Tensor, y: torch.Tensor, root, steps: int) -> L.Trainer:
    L.seed_everything(0, workers=True)
    trainer = L.Trainer(max_steps=steps, logger=False, enable_progress_bar=False, enable_model_summary=False,
                        default_root_dir=root, deterministic=True, num_sanity_val_steps=0)
    model.fit_normalization(x, y)
    trainer.fit(model, DataLoader(TensorDataset(x, y), batch_size=128, shuffle=True))
    return trainer


@pytest.mark.slow  # trains an MLP
def test_learns_one_step_dynamics_and_reloads_identically(tmp_path):
    x, y = pendulum_patterns(2000, seed=0)
    L.seed_everything(0)
    model = ResidualMLP(n_joints=1, hidden=16, lr=1e-2)
    trainer = train(model, x, y, tmp_path, steps=2000)
    xt, yt = pendulum_patterns(500, seed=1)
    r = model.residual(xt, yt).detach()
    # The increment is dt * (...) with std ~0.07; the residual must be a small fraction of it.
    increment_std = (yt[:, 0] - xt[:, 1]).std()
    assert r.pow(2).mean().sqrt() < 0.05 * increment_std
    path = tmp_path / "mlp.ckpt"
    trainer.save_checkpoint(path)
    reloaded = ResidualMLP.load_from_checkpoint(path)
    assert torch.equal(reloaded(xt), model(xt))


def test_training_is_deterministic(tmp_path):
    x, y = pendulum_patterns(256, seed=0)
    models = []
    for run in ("a", "b"):
        L.seed_everything(0)
        models.append(ResidualMLP(1, hidden=8))
        train(models[-1], x, y, tmp_path / run, steps=20)
    a, b = models
    assert all(torch.equal(p, q) for p, q in zip(a.state_dict().values(), b.state_dict().values()))


def test_fit_without_normalization_is_refused(tmp_path):
    x, y = pendulum_patterns(64, seed=0)
    trainer = L.Trainer(max_steps=1, logger=False, enable_progress_bar=False, default_root_dir=tmp_path)
    with pytest.raises(RuntimeError, match="fit_normalization"):
        trainer.fit(ResidualMLP(1), DataLoader(TensorDataset(x, y), batch_size=8))


@pytest.mark.parametrize("kwargs, match", [({"activation": "cosine"}, "activation"),
                                           ({"hidden": 0}, "hidden"), ({"hidden": []}, "hidden")])
def test_bad_sizes_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ResidualMLP(2, **kwargs)


def test_batches_are_those_of_a_dataloader_over_a_random_sampler():
    x, y = pendulum_patterns(300, seed=1)
    steps, size = 37, 64
    rows = draws_with_replacement(len(x), steps * size, torch.Generator().manual_seed(5)).view(steps, size)
    sampler = RandomSampler(range(len(x)), replacement=True, num_samples=steps * size,
                            generator=torch.Generator().manual_seed(5))
    reference = list(DataLoader(TensorDataset(x, y), batch_size=size, sampler=sampler))
    ours = list(Batches(x, y, rows))
    assert len(ours) == len(reference) == steps
    for (a, b), (c, d) in zip(ours, reference):
        assert torch.equal(a, c) and torch.equal(b, d)


def test_lightning_training_is_plain_adam_on_the_batches(tmp_path):
    """The manual optimisation in `training_step` does what a plain torch loop does, bit for bit."""
    x, y = pendulum_patterns(500, seed=2)
    rows = draws_with_replacement(len(x), 60 * 32, torch.Generator().manual_seed(0)).view(60, 32)
    torch.manual_seed(3)
    model = ResidualMLP(n_joints=1, hidden=8, lr=1e-2)
    model.fit_normalization(x, y)
    plain = copy.deepcopy(model)
    trainer = L.Trainer(max_steps=60, logger=False, enable_progress_bar=False, enable_model_summary=False,
                        enable_checkpointing=False, default_root_dir=tmp_path)
    trainer.fit(model, Batches(x, y, rows))
    optimizer = torch.optim.Adam(plain.parameters(), lr=1e-2)
    for i in rows:
        loss = plain._loss((x[i], y[i]))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert trainer.global_step == 60
    for (name, a), b in zip(model.state_dict().items(), plain.state_dict().values()):
        assert torch.equal(a, b), name
