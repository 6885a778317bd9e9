"""Preview images after each validation (IWE without / with the predicted warp, depth) as MLflow artifacts."""

from __future__ import annotations

import lightning as L

from evdepth.tracking.training_run import TrainingRun


class PreviewImages(L.Callback):
    """Log the schedule's ``preview`` images (set by its validation step) under ``images/step_XXXXXX/``."""

    def __init__(self, run: TrainingRun) -> None:
        self.run = run

    def on_validation_epoch_end(self, trainer: L.Trainer, module: L.LightningModule) -> None:
        if trainer.is_global_zero and not trainer.sanity_checking and getattr(module, "preview", None):
            self.run.log_images(module.preview, f"images/step_{trainer.global_step:06d}")
            module.preview = {}
