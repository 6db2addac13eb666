"""What a training run prints: each log record once, no advertisements, Lightning's progress bar on
a terminal and one line per epoch (loss, validation AP when it ran, time per epoch, ETA) elsewhere.

Why this is needed (Lightning 2.6): ``import lightning`` gives the ``lightning`` logger a console
handler of its own and leaves it propagating, so once the root logger has a handler every
Lightning INFO record is printed twice; ``Trainer`` logs a "Tip" advertising litlogger / litmodels
on every run; and outside a terminal the progress bar writes carriage-return updates that read as
one long line (or, for rich, a last frame with no history).
"""

from __future__ import annotations

import datetime
import logging
import sys
import time

import lightning as L

# The logger of the per-epoch lines: shown at INFO even where a command quiets the root logger,
# since it stands in for the progress bar.
PROGRESS_LOGGER = "plot_train.train.progress"
LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"
# Loggers whose records carry Lightning's advertisements (rank_zero_info).
_LIGHTNING_INFO_LOGGERS = ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero")

log = logging.getLogger(PROGRESS_LOGGER)


def show_bar(progress: bool | None) -> bool:
    """Whether to show Lightning's progress bar: ``progress`` when given, else whether stderr is a terminal."""
    return sys.stderr.isatty() if progress is None else bool(progress)


class _DropAdvertisements(logging.Filter):
    """Drops Lightning's "Tip: ... try installing litlogger / litmodels" records."""

    def filter(self, record: logging.LogRecord) -> bool:
        msg = str(record.msg)
        return not ("Tip:" in msg and ("litlogger" in msg or "litmodels" in msg))


def configure_logging(level: int = logging.INFO) -> None:
    """One console handler (the root's, at ``level``, ``LOG_FORMAT``) for every record, Lightning's
    included; Lightning's advertisements dropped; the per-epoch lines always shown. Idempotent:
    commands call it first thing in ``run``; a root logger that has handlers already (pytest's, an
    embedding program's) is left as it is."""
    if not logging.getLogger().handlers:
        logging.basicConfig(level=level, format=LOG_FORMAT)
    # ``lightning`` (the unified package) adds its own StreamHandler at import; drop it, so that its
    # records reach the root handler alone. Its level (INFO) stays: Lightning's own INFO lines show.
    lightning_logger = logging.getLogger("lightning")
    for handler in list(lightning_logger.handlers):
        if type(handler) is logging.StreamHandler:
            lightning_logger.removeHandler(handler)
    lightning_logger.propagate = True
    for name in _LIGHTNING_INFO_LOGGERS:
        target = logging.getLogger(name)
        if not any(isinstance(f, _DropAdvertisements) for f in target.filters):
            target.addFilter(_DropAdvertisements())
    logging.getLogger(PROGRESS_LOGGER).setLevel(logging.INFO)


def _duration(seconds: float) -> str:
    return str(datetime.timedelta(seconds=round(max(seconds, 0.0))))


class EpochLine(L.Callback):
    """Logs one line per training epoch on rank zero (counted from 1), e.g.
    ``epoch 3/20: loss 0.412, val/AP3d_R40/Car/0.5/moderate 12.34, 1.8 s/epoch, ETA 0:00:30``.

    ``loss``: the mean of the epoch's training losses; the AP appears on epochs that validated;
    the ETA is the mean epoch time of this run times the epochs left. With ``every_epoch`` False
    (a progress bar is showing) only validated epochs get a line, with the AP alone.
    """

    def __init__(self, *, monitor: str, every_epoch: bool = True) -> None:
        self.monitor = monitor
        self.every_epoch = every_epoch
        self._t0 = 0.0
        self._first_epoch = 0
        self._loss_sum = None
        self._batches = 0
        self._validated = False

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._t0 = time.perf_counter()
        self._first_epoch = trainer.current_epoch

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._loss_sum, self._batches, self._validated = None, 0, False

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int) -> None:
        loss = outputs.get("loss") if isinstance(outputs, dict) else outputs
        if loss is None:
            return
        # summed on the device: no host sync per step
        loss = loss.detach()
        self._loss_sum = loss if self._loss_sum is None else self._loss_sum + loss
        self._batches += 1

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.sanity_checking:
            self._validated = True

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero or not (self.every_epoch or self._validated):
            return
        epoch = trainer.current_epoch
        parts = []
        if self.every_epoch and self._batches:
            parts.append(f"loss {float(self._loss_sum) / self._batches:.4g}")
        ap = trainer.callback_metrics.get(self.monitor)
        if self._validated and ap is not None:
            parts.append(f"{self.monitor} {float(ap):.2f}")
        if self.every_epoch:
            done = epoch + 1 - self._first_epoch
            per_epoch = (time.perf_counter() - self._t0) / max(done, 1)
            parts.append(f"{per_epoch:.1f} s/epoch")
            if trainer.max_epochs is not None and trainer.max_epochs > 0:
                parts.append(f"ETA {_duration(per_epoch * (trainer.max_epochs - epoch - 1))}")
        total = f"/{trainer.max_epochs}" if trainer.max_epochs and trainer.max_epochs > 0 else ""
        log.info("epoch %d%s: %s", epoch + 1, total, ", ".join(parts))
