import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, TensorDataset

from fdi.rbf.classifier import RBFClassifier
from fdi.rbf import fit
from fdi.rbf.callbacks import FSCallback, SOMCallback
from tests.tolerances import ROUNDING


def two_clusters(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Fault-free patterns near 0, fault-1 patterns near (1, 1)."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(2 * n, 2, generator=g, dtype=torch.float64) * 0.1
    x[n:] += 1.0
    y = torch.zeros(2 * n, 1, dtype=torch.float64)
    y[n:] = 1.0
    return x, y


@pytest.mark.parametrize("callback", [FSCallback(criterion="gcv"), SOMCallback(t_max=200)])
def test_checkpoint_holds_the_fitted_head(tmp_path, callback):
    x, y = two_clusters(30, seed=0)
    model = RBFClassifier(radii=[0.3, 0.3], fault_names=["f1"], eval_sets=["train", "test"])
    trainer = L.Trainer(max_epochs=1, logger=False, enable_progress_bar=False, enable_model_summary=False,
                        default_root_dir=tmp_path, callbacks=[callback], num_sanity_val_steps=0)
    trainer.fit(model, DataLoader(TensorDataset(x, y), batch_size=16))
    # No optimiser step is taken, so ModelCheckpoint writes nothing; a checkpoint saved from the
    # trainer after fit must hold the head fitted in on_train_start.
    ckpt = tmp_path / "rbf.ckpt"
    trainer.save_checkpoint(ckpt)
    reloaded = RBFClassifier.load_from_checkpoint(ckpt)
    assert reloaded.rbfn.n_centers == model.rbfn.n_centers > 0
    xt, yt = two_clusters(30, seed=1)
    assert torch.equal(reloaded(xt), model(xt))
    # The callback solved the same problem as fdi.rbf.fit on the concatenated batches.
    direct = fit(x, y, torch.tensor([0.3, 0.3], dtype=torch.float64), callback.method, **callback.options)
    torch.testing.assert_close(model(xt), direct(xt), rtol=0, atol=ROUNDING)
    assert ((model(xt) > 0.5).double() == yt).double().mean() > 0.95
    loaders = [DataLoader(TensorDataset(a, b), batch_size=7) for a, b in ((x, y), (xt, yt))]
    logged = trainer.test(model, loaders, verbose=False)
    for name, (a, b), log in zip(("train", "test"), ((x, y), (xt, yt)), logged):
        sse = (model(a) - b).pow(2).sum(0)
        assert torch.allclose(model.sse[name], sse, rtol=1e-12)  # exact float64 sums over batches
        assert model.count[name] == len(a)
        assert log[f"rbf/sse_{name}_f1"] == pytest.approx(float(sse[0]), rel=1e-6)  # logged as float32
        assert log[f"rbf/mse_{name}_f1"] == pytest.approx(float(sse[0]) / len(a), rel=1e-6)


def test_training_without_a_selection_callback_is_refused(tmp_path):
    x, y = two_clusters(5, seed=0)
    trainer = L.Trainer(max_epochs=1, logger=False, enable_progress_bar=False, default_root_dir=tmp_path)
    with pytest.raises(RuntimeError, match="centre-selection callback"):
        trainer.fit(RBFClassifier([0.3, 0.3], ["f1"]), DataLoader(TensorDataset(x, y), batch_size=4))
