"""The fault classifier: an RBF network (`fdi.rbf.RBFN`) as a LightningModule.

Nothing here is trained by gradient descent: one of the `fdi.rbf.callbacks` (FS, SOM, GRR, LRR)
chooses the centres and solves the output weights in closed form in `on_train_start`, before any
checkpoint is written, so every checkpoint holds the fitted head. Its test step measures the sum
of squared errors per output on each test dataloader, named by `eval_sets` (e.g. the training and
the test patterns): exact float64 sums in `sse`, float32 copies logged as `rbf/sse_<set>_<fault>`
and, divided by the pattern count, `rbf/mse_<set>_<fault>`.
"""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L
import torch

from fdi.rbf.network import RBFN


class RBFClassifier(L.LightningModule):
    """[residual, joint velocities] → one output per fault class (1 while that fault is active)."""

    def __init__(self, radii: Sequence[float], fault_names: Sequence[str], basis: str = "cauchy",
                 bias: bool = False, eval_sets: Sequence[str] = ("test",)) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.fault_names, self.eval_sets = list(fault_names), list(eval_sets)
        self.rbfn = RBFN(torch.tensor(list(radii), dtype=torch.float64), len(self.fault_names),
                         basis=basis, bias=bias)
        self.automatic_optimization = False  # the head is solved in closed form by a callback
        self.sse: dict[str, torch.Tensor] = {}  # eval set -> float64 sum of squared errors per output
        self.count: dict[str, int] = {}         # eval set -> number of patterns

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.rbfn(x.to(self.rbfn.radii))

    def training_step(self, batch: Sequence[torch.Tensor], batch_idx: int) -> None:
        if self.rbfn.n_centers == 0:
            raise RuntimeError("RBFClassifier has no centres: add a centre-selection callback "
                               "(fdi.rbf.callbacks.FSCallback, SOMCallback, GRRCallback or LRRCallback)")

    def on_test_epoch_start(self) -> None:
        self.sse, self.count = {}, {}

    def test_step(self, batch: Sequence[torch.Tensor], batch_idx: int, dataloader_idx: int = 0) -> None:
        name = self.eval_sets[dataloader_idx]
        x, y = batch[0], batch[1]
        self.sse[name] = self.sse.get(name, 0) + (self(x) - y.to(self.rbfn.radii)).pow(2).sum(0)
        self.count[name] = self.count.get(name, 0) + len(x)

    def on_test_epoch_end(self) -> None:
        for name, sse in self.sse.items():
            for k, fault in enumerate(self.fault_names):
                self.log(f"rbf/sse_{name}_{fault}", sse[k].item(), add_dataloader_idx=False)
                self.log(f"rbf/mse_{name}_{fault}", sse[k].item() / self.count[name], add_dataloader_idx=False)

    def configure_optimizers(self) -> None:
        return None
