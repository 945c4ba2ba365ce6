"""Progress of the long stages (simulation, training, centre selection, evaluation), for people and logs.

On a terminal each stage draws one bar; otherwise (output to a file: a SLURM job, a CI log) it logs a
line at every tenth of the way, so that a long run's log stays small. `stage()` for the pipeline's own
loops, `StageBar` for a Lightning `Trainer`, `quiet_third_party()` for the messages a user cannot
act on, `log_warnings()` for the rest as log lines.
"""

from __future__ import annotations

import logging
import sys
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import lightning as L
from lightning.pytorch.callbacks import ProgressBar
from tqdm.auto import tqdm

log = logging.getLogger("fdi.progress")


def interactive() -> bool:
    """Whether both output streams are terminals (a bar would otherwise fill a file with redraws)."""
    return sys.stdout.isatty() and sys.stderr.isatty()


class Stage:
    """One long stage of `total` steps: a bar on a terminal, else a log line at each 10 %; a closing
    line with the time taken in both cases."""

    def __init__(self, name: str, total: int = 1, unit: str = "step", bar: bool | None = None):
        self.name, self.total, self.unit, self.done = name, max(int(total), 1), unit, 0
        self.started = time.perf_counter()
        self._bar = tqdm(total=self.total, desc=name, unit=unit, dynamic_ncols=True, leave=False) \
            if (interactive() if bar is None else bar) else None
        self._tenths = 0

    def update(self, done: int, total: int | None = None, **status: float) -> None:
        """`done` steps of `total` (default: as given before) done; `status` (e.g. loss) shows beside
        the bar or in the log line."""
        if total is not None and total != self.total:
            self.total = max(int(total), 1)
            if self._bar is not None:
                self._bar.reset(self.total)
        steps, self.done = min(done, self.total) - self.done, min(done, self.total)
        if self._bar is not None:
            if status:
                self._bar.set_postfix({k: f"{v:.4g}" for k, v in status.items()}, refresh=False)
            self._bar.update(steps)
            return
        tenths = 10 * self.done // self.total
        if tenths > self._tenths and self.done < self.total:
            self._tenths = tenths
            extra = "".join(f", {k} {v:.4g}" for k, v in status.items())
            log.info("%s: %d %% (%d/%d %ss, %.0f s%s)", self.name, 100 * self.done // self.total, self.done,
                     self.total, self.unit,
                     time.perf_counter() - self.started, extra)

    def reports(self, done: int) -> bool:
        """Whether `update(done)` would show a status: the bar refreshes it at every 1 %, the log at
        each 10 % (so a caller can skip computing it otherwise)."""
        if self._bar is not None:
            return done % max(1, self.total // 100) == 0
        return 10 * min(done, self.total) // self.total > self._tenths and done < self.total

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        log.info("%s: done in %.1f s", self.name, time.perf_counter() - self.started)


@contextmanager
def stage(name: str, total: int = 1, unit: str = "step") -> Iterator[Stage]:
    """A `Stage` closed at the end of the block (also when it raises: the bar does not linger)."""
    s = Stage(name, total, unit)
    try:
        yield s
    finally:
        s.close()


class StageBar(ProgressBar):
    """Lightning's progress bar as one `Stage` over a `fit`'s training steps (no validation or test
    bars: those passes are short), with the training loss when the module logs `train_loss`."""

    def __init__(self, name: str):
        super().__init__()
        self.name, self._stage, self._enabled = name, None, True

    def disable(self) -> None:
        self._enabled = False

    def enable(self) -> None:
        self._enabled = True

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._enabled:
            total = trainer.max_steps if trainer.max_steps > 0 else trainer.num_training_batches * trainer.max_epochs
            self._stage = Stage(self.name, total)

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch,
                           batch_idx: int) -> None:
        if self._stage is not None:
            done = self._stage.done + 1
            # trainer.callback_metrics costs more than a small network's step: read only when shown
            loss = trainer.callback_metrics.get("train_loss") if self._stage.reports(done) else None
            self._stage.update(done, **({} if loss is None else {"loss": float(loss)}))

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._stage is not None:
            self._stage.close()
            self._stage = None


def quiet_third_party() -> None:
    """Silence what the user cannot act on: Lightning's info lines (tips to install its cloud packages,
    accelerator availability, seeds) and its warnings about our own data loaders and logging cadence."""
    logging.getLogger("lightning").setLevel(logging.WARNING)
    logging.getLogger("lightning.pytorch").setLevel(logging.WARNING)
    logging.getLogger("lightning.fabric").setLevel(logging.WARNING)
    for message in (".*does not have many workers.*", ".*number of training batches.*log_every_n_steps.*",
                    ".*`isinstance\\(treespec, LeafSpec\\)` is deprecated.*"):
        warnings.filterwarnings("ignore", message=message)


def log_warnings() -> None:
    """Warnings (fdi's own: saturated torques, a cache entry recomputed) as one log line each, in
    place of Python's two stderr lines with the source line of the call."""
    warnings.formatwarning = lambda message, category, *_args, **_kwargs: f"{category.__name__}: {message}"
    logging.captureWarnings(True)
