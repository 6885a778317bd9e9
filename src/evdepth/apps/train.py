"""``evdepth-train``: self-supervised training of the depth / ego-motion network (offline, online, transfer).

Examples::

    evdepth-train --help                                  # config groups and options
    evdepth-train experiment=smoke                        # a complete tiny run (~1 min on 2 CPU cores)
    evdepth-train experiment=main                         # the main job: offline training + evaluation
    evdepth-train schedule=online schedule.stream.sequences=5
    evdepth-train schedule=pretrain_online experiment=transfer_smoke
    evdepth-train -m loss.geo_weight=0,0.05 hydra/launcher=local_joblib   # sweep: parent + child runs
    evdepth-train resume=outputs/2026-12-13/23-10-00_3fa9c1   # resume a killed run into its MLflow run
    evdepth-train schedule=online resume=outputs/...      # online: the stream goes on at the next window
    evdepth-train trainer=ddp_cpu                         # offline DDP over 2 CPU processes

Outputs (Hydra run dir, one per run: ``outputs/<date>/<time>_<random suffix>``): ``checkpoints/`` (+
``run.json``), ``eval.json``, ``result.json``, curves; everything is also logged to MLflow (``logger`` group).

A bad config value or file exits with status 2 and one line naming it; non-finite values during training
(:class:`~evdepth.train.recurrent.NonFiniteError`) with status 1 and one line naming the step and the
tensor; SIGTERM with status 143 (:mod:`evdepth.apps.cli`) — the MLflow run is then FAILED or KILLED.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from lightning.pytorch.utilities.rank_zero import rank_zero_only
from omegaconf import DictConfig

from evdepth.apps.cli import cli_errors, stop_on_sigterm
from evdepth.train.recurrent import NonFiniteError
from evdepth.train.runner import train
from evdepth.train.stages import TrainResult


def summarise(result: TrainResult) -> list[str]:
    """Console lines: per stage its checkpoint, held-out metrics vs the baseline, throughput."""
    lines = [f"run dir: {result.run_dir}" + (f"; MLflow run {result.run_id}" if result.run_id else "")]
    for s in result.stages:
        lines.append(f"[{s.name}] checkpoint: {s.checkpoint}")
        if "abs_rel" in s.metrics and "abs_rel" in s.baseline:
            ratio = s.metrics["abs_rel"] / max(s.baseline["abs_rel"], 1e-12)
            lines.append(
                f"  held-out AbsRel (median scaled) {s.metrics['abs_rel']:.4f} vs constant depth "
                f"{s.baseline['abs_rel']:.4f} (ratio {ratio:.3f})"
            )
        if "rsat" in s.metrics:
            lines.append(f"  held-out RSAT {s.metrics['rsat']:.4f}")
        for k, v in s.throughput.items():
            lines.append(f"  {k} = {v:.2f}")
    return lines


@hydra.main(version_base="1.3", config_path="pkg://evdepth.conf", config_name="train")
def main(cfg: DictConfig) -> None:
    with cli_errors("evdepth-train", {NonFiniteError: 1}), stop_on_sigterm():
        result = train(cfg, Path(HydraConfig.get().runtime.output_dir))
    if rank_zero_only.rank == 0:
        print("\n".join(summarise(result)))


if __name__ == "__main__":
    main()
