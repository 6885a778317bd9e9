"""``evdepth-eval``: evaluate a trained network on held-out sequences (docs/design.md §8).

Examples::

    evdepth-eval ckpt=outputs/2026-12-13/12-00-00/checkpoints/last.ckpt   # what and how the run evaluated
    evdepth-eval run_id=0123456789abcdef               # the run's checkpoint artifact, logged back into it
    evdepth-eval ckpt=last.ckpt backend=kernel max_bins=null   # the run's data, another backend, every bin
    evdepth-eval ckpt=net.pt data_path=/data/held_out backend=kernel device=cuda max_bins=200
    evdepth-eval ckpt=last.ckpt dataset=dsec dataset.root=/data/dsec split=train   # reports the approx. ratio
    evdepth-eval ckpt=last.ckpt dataset=dsec dataset.root=/data/dsec split=val disparity.approx_ratio=312.5
    evdepth-eval ckpt=last.ckpt dataset=dsec dataset.root=/data/dsec split=test disparity.approx_ratio=312.5 \
        submission.dir=dsec_submission submission.timestamps=/data/dsec/test_disparity_timestamps

A checkpoint of ``evdepth-train`` records its run's config; unless set on the command line, the dataset
(with its crop and size), the split, sequences and bins of the run's held-out evaluation, its ``loss``
section (the window ``loss.window`` / ``loss.base``, the motion model), its model and its backend are the
run's (:mod:`evdepth.apps.eval_config`), and the printout names them. A plain state dict needs ``dataset=`` or
``data_path=``.
The network (``model`` group) gets the weights of ``ckpt`` (a Lightning checkpoint of ``evdepth-train``,
network under ``net.``, or a plain state_dict) or of the checkpoint artifact of MLflow run ``run_id``. It runs
over the ``split`` of the cached ``dataset`` (generated or converted on first use) or over ``data_path``.
The paper's tables (:mod:`evdepth.eval.tables`: Table 1 depth MAE per cutoff, Table 2 disparity per scale
mode) and every metric are printed next to the constant-depth / zero-flow baseline, written to
``eval.json`` in the Hydra run dir with the pictures under ``images/``, and logged into the MLflow run
(``eval/*`` metrics, ``eval/tables.md`` and the other ``eval/`` artifacts) when ``run_id`` is given or the
checkpoint folder names its run (``run.json`` of evdepth-train). ``submission.dir`` also writes the DSEC
benchmark PNGs (:mod:`evdepth.eval.submission`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from evdepth.apps.cli import cli_errors, stop_on_sigterm
from evdepth.apps.eval_config import (
    RunSettings,
    command_line_keys,
    describe,
    eval_protocol,
    eval_settings,
    require_named_data,
    with_run_settings,
)
from evdepth.atomic import atomic_path
from evdepth.components import build_backend, build_net
from evdepth.data.format import SequenceFile
from evdepth.data.selection import select_sequence_files
from evdepth.errors import input_error
from evdepth.eval.evaluate import EvalResult, evaluate_sequences
from evdepth.eval.protocol import HeldOutProtocol
from evdepth.eval.result_report import format_table, result_document, write_json
from evdepth.eval.submission import SubmissionWriter, plan_sequence
from evdepth.eval.tables import Table, paper_tables, tables_markdown
from evdepth.eval.weights import StoredWeights, apply_weights, read_state_dict
from evdepth.viz import save_png

RESULT_FILE = "eval.json"
TABLES_FILE = "tables.md"
#: Provenance attribute naming a recorded sequence (the DSEC reader writes it): its submission folder.
SEQUENCE_ATTR = "sequence"
IMAGE_DIR = "images"
# The run record evdepth-train writes next to its checkpoints (evdepth.train.checkpoints.RUN_FILE).
RUN_RECORD = "run.json"


def resolve_device(name: str) -> torch.device:
    """``auto`` -> cuda if available else cpu; anything else must be a valid, available torch device."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as e:
        raise input_error("device", "device", "auto, cpu, cuda or cuda:N", repr(name)) from e
    if device.type == "cuda" and not torch.cuda.is_available():
        raise input_error("device", "device", "an available device (no CUDA GPU here)", repr(name))
    return device


def held_out_files(cfg: DictConfig, protocol: HeldOutProtocol) -> tuple[list[Path], str]:
    """The sequence files to evaluate (``data_path``, else those of ``protocol``) and a description of
    where they come from (:func:`~evdepth.data.selection.select_sequence_files`)."""
    files, source = select_sequence_files(
        cfg.data_path,
        protocol.split,
        protocol.dataset,
        cfg.cache_root,
        num_workers=cfg.num_workers,
        progress=cfg.progress,
    )
    if protocol.sequences is not None:
        files = files[: int(protocol.sequences)]
    return files, source


def submission_writer(cfg: DictConfig, files: list[Path]) -> SubmissionWriter | None:
    """The DSEC submission writer of ``submission.*`` for ``files`` (None without ``submission.dir``)."""
    sub = cfg.submission
    if sub.dir is None:
        return None
    if sub.timestamps is None:
        raise input_error(
            "submission", "submission.timestamps", "the folder of DSEC's test_disparity_timestamps CSVs", None
        )
    if cfg.disparity.approx_ratio is None:
        raise input_error(
            "submission",
            "disparity.approx_ratio",
            "the training-split ratio (disp_ratio_estimate of evdepth-eval split=train)",
            None,
        )
    plans = []
    for f in files:
        with SequenceFile(f, check="index") as sf:
            if SEQUENCE_ATTR not in sf.attrs:
                raise input_error(str(f), f"provenance/{SEQUENCE_ATTR}", "the DSEC sequence name", "missing")
            name = str(sf.attrs[SEQUENCE_ATTR])
            timing = sub.get("timing", "nearest_edge")
            plans.append(plan_sequence(name, sf.bins.t_edges, sub.timestamps, sub.tolerance, timing))
    return SubmissionWriter(sub.dir, plans, cfg.disparity.approx_ratio, sub.compression)


def checkpoint_run(ckpt: Path) -> tuple[str, str] | None:
    """(tracking URI, run id) of the run that wrote ``ckpt``, from the run record next to it, if any.

    The record is ``evdepth.train.checkpoints.RUN_FILE`` (JSON with ``tracking_uri`` and ``run_id``), read
    here directly: importing the training package pulls in Lightning (seconds of imports).
    """
    record = ckpt.parent / RUN_RECORD
    if not record.is_file():
        return None
    try:
        doc = json.loads(record.read_text())
        return str(doc["tracking_uri"]), str(doc["run_id"])
    except (ValueError, KeyError, TypeError) as e:
        raise input_error(str(record), "run record", "JSON with tracking_uri and run_id", repr(e)) from e


def recorded_config(
    stored: StoredWeights, run_id: str | None, tracking_uri: str | None
) -> tuple[dict | None, str | None, str]:
    """(config, schedule module, where it was read) of the training run of a checkpoint: the config it
    records, else the ``config.yaml`` of its MLflow run (when it has one); (None, None, "") if neither."""
    record = stored.record or {}
    if isinstance(record.get("config"), dict):
        return record["config"], record.get("schedule"), "checkpoint"
    if run_id is not None:
        from evdepth.eval.runs import CONFIG_ARTIFACT, run_config

        found = run_config(run_id, tracking_uri)
        if found is not None:
            return found, record.get("schedule"), f"MLflow run {run_id} {CONFIG_ARTIFACT}"
    return None, None, ""


def run_settings(
    cfg: DictConfig,
    stored: StoredWeights,
    ckpt: Path,
    overrides: Sequence[str] | None,
    run_id: str | None,
    tracking_uri: str | None,
) -> RunSettings:
    """The eval config to run: ``cfg`` with the settings of the checkpoint's training run where the
    command-line ``overrides`` did not set them (:mod:`evdepth.apps.eval_config`); ``cfg`` as it is when
    ``overrides`` is None."""
    if overrides is None:
        return RunSettings(cfg)
    user_keys = command_line_keys(overrides)
    train_cfg, schedule, source = recorded_config(stored, run_id, tracking_uri)
    if train_cfg is None:
        require_named_data(cfg, user_keys, str(ckpt))
        return RunSettings(cfg)
    return with_run_settings(cfg, train_cfg, schedule, user_keys, source)


def run(cfg: DictConfig, run_dir: Path, overrides: Sequence[str] | None = None) -> tuple[EvalResult, dict]:
    """Evaluate as configured; returns the result and the JSON document written to ``run_dir``.

    ``overrides``: the command-line overrides that composed ``cfg`` (``evdepth-eval`` passes Hydra's):
    every setting they leave unset comes from the checkpoint's training run (:func:`run_settings`).
    None: ``cfg`` is evaluated as it is.
    """
    if (cfg.ckpt is None) == (cfg.run_id is None):
        raise input_error(
            "evdepth-eval",
            "ckpt / run_id",
            "exactly one of ckpt=<file> or run_id=<run id>",
            f"ckpt={cfg.ckpt!r}, run_id={cfg.run_id!r}",
        )
    tracking_uri, run_id = None, None
    if cfg.run_id is not None:
        from evdepth.eval.runs import download_run_checkpoint, resolve_tracking_uri

        tracking_uri, run_id = resolve_tracking_uri(cfg.tracking_uri), str(cfg.run_id)
        ckpt = download_run_checkpoint(run_id, tracking_uri, run_dir / "checkpoint", cfg.ckpt_artifact)
    else:
        ckpt = Path(str(cfg.ckpt)).expanduser()
        if not ckpt.is_file():
            raise input_error("ckpt", "ckpt", "an existing checkpoint file", f"'{ckpt}' does not exist")
        found = checkpoint_run(ckpt)
        if found is not None:
            tracking_uri, run_id = found
            if cfg.tracking_uri is not None:
                tracking_uri = str(cfg.tracking_uri)
    if cfg.threads is not None:
        if isinstance(cfg.threads, bool) or not isinstance(cfg.threads, int) or cfg.threads < 1:
            raise input_error("threads", "threads", "null or an integer >= 1", repr(cfg.threads))
        torch.set_num_threads(cfg.threads)
    stored = read_state_dict(ckpt)
    settings = run_settings(cfg, stored, ckpt, overrides, run_id, tracking_uri)
    cfg = settings.cfg
    net = build_net(cfg.model)
    apply_weights(net, stored, str(ckpt))
    protocol = eval_protocol(cfg)
    files, source = held_out_files(cfg, protocol)
    backend = build_backend(cfg.backend, cfg.loss.motion)
    writer = submission_writer(cfg, files)
    scoring = eval_settings(cfg, protocol)
    device = resolve_device(str(cfg.device))
    result = evaluate_sequences(
        net, files, backend, scoring, device=device, on_depth=writer, progress=cfg.progress
    )
    if writer is not None:
        missing = writer.missing()
        if missing:
            result.notes.append(f"submission: {len(missing)} PNGs not written (e.g. {missing[0]}: max_bins?)")
    tables = paper_tables(result, scoring.cutoffs, scoring.city_scales)
    markdown = tables_markdown(tables) if tables else None
    if markdown:
        with atomic_path(run_dir / TABLES_FILE) as tmp:
            tmp.write_text(markdown)
    image_dir = run_dir / IMAGE_DIR
    for name, img in result.images.items():
        save_png(image_dir / f"{name}.png", img, scale=cfg.images.scale)
    document = result_document(
        result,
        checkpoint=str(ckpt),
        run_id=run_id,
        global_step=stored.global_step,
        data=source,
        sequences=[str(f) for f in files],
        backend=cfg.backend.name,
        run_config=settings.source,
        from_run=settings.taken,
        set_on_command_line=settings.kept,
        tables=[t.as_dict() for t in tables],
        submission=None if writer is None else str(writer.root),
        config=OmegaConf.to_container(cfg, resolve=True),
    )
    json_path = write_json(run_dir / RESULT_FILE, document)
    if run_id is not None and cfg.log_to_run:
        from evdepth.eval.runs import log_evaluation

        log_evaluation(
            run_id,
            tracking_uri,
            result,
            json_path,
            image_dir if result.images else None,
            step=stored.global_step or 0,
            tables_markdown=markdown,
        )
    return result, document


@hydra.main(version_base="1.3", config_path="pkg://evdepth.conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with cli_errors("evdepth-eval"), stop_on_sigterm():
        result, document = run(cfg, run_dir, list(HydraConfig.get().overrides.task))
    print(
        f"checkpoint: {document['checkpoint']}"
        + (f" (MLflow run {document['run_id']})" if document["run_id"] else "")
    )
    taken = describe(document["from_run"], document["set_on_command_line"], document["run_config"])
    if taken:
        print(taken)
    print(f"data: {document['data']}, {len(document['sequences'])} sequences")
    for table in document["tables"]:
        print(Table(**table).to_text(), end="\n\n")
    print(format_table(result))
    if document["submission"]:
        print(f"DSEC submission: {document['submission']}")
    print(f"results: {run_dir / RESULT_FILE}" + (f"; images: {run_dir / IMAGE_DIR}" if result.images else ""))
