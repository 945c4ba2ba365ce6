"""Stage progress for log files: a line per tenth and a closing line, never one per step."""

import logging
import warnings

import lightning as L
import torch
from torch.utils.data import DataLoader, TensorDataset

from fdi import progress


def test_log_lines_at_each_tenth(caplog):
    caplog.set_level(logging.INFO, logger="fdi.progress")
    with progress.stage("work", 1000) as stage:
        for done in range(1, 1001):
            stage.update(done, loss=1.0 / done)
    lines = [r.getMessage() for r in caplog.records]
    assert [line.split(":")[1].split("%")[0].strip() for line in lines[:-1]] == [str(10 * k) for k in range(1, 10)]
    assert lines[0].startswith("work: 10 % (100/1000 steps") and "loss 0.01)" in lines[0]
    assert lines[-1].startswith("work: done in ")


def test_total_given_later_and_closing_on_error(caplog):
    caplog.set_level(logging.INFO, logger="fdi.progress")
    try:
        with progress.stage("sim", unit="sample") as stage:
            stage.update(1, 4)
            stage.update(2, 4)
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert [r.getMessage().split(" (")[0] for r in caplog.records][:2] == ["sim: 25 %", "sim: 50 %"]
    assert caplog.records[-1].getMessage().startswith("sim: done in")


class Tiny(L.LightningModule):
    def __init__(self):
        super().__init__()
        self.layer = torch.nn.Linear(1, 1)

    def training_step(self, batch, batch_idx):
        loss = self.layer(batch[0]).pow(2).mean()
        self.log("train_loss", loss)
        return loss

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def test_lightning_fit_logs_tenths_not_steps(caplog, tmp_path):
    caplog.set_level(logging.INFO)
    progress.quiet_third_party()
    trainer = L.Trainer(max_steps=200, max_epochs=1, logger=False, enable_checkpointing=False,
                        enable_model_summary=False, default_root_dir=tmp_path, accelerator="cpu",
                        callbacks=[progress.StageBar("fit")])
    trainer.fit(Tiny(), DataLoader(TensorDataset(torch.ones(400, 1)), batch_size=2))
    mine = [r.getMessage() for r in caplog.records if r.name == "fdi.progress"]
    assert len(mine) == 10 and mine[0].startswith("fit: 10 % (20/200 steps") and "loss" in mine[0]
    assert not [r for r in caplog.records if r.name.startswith("lightning")]  # no tips, no accelerator lines


def test_warnings_become_one_log_line(caplog, monkeypatch):
    monkeypatch.setattr(warnings, "formatwarning", warnings.formatwarning)  # restored after the test
    progress.log_warnings()
    try:
        with caplog.at_level(logging.WARNING, logger="py.warnings"), warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.warn("simulate: 3 of 40 commanded torques saturated", stacklevel=1)
    finally:
        logging.captureWarnings(False)
    assert [r.getMessage() for r in caplog.records] == ["UserWarning: simulate: 3 of 40 commanded torques saturated"]
