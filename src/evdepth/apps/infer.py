"""``evdepth-infer``: run a trained network on any recording and look at it (docs/design.md §8.5).

Examples::

    evdepth-infer ckpt=outputs/2026-12-13/12-00-00/checkpoints/last.ckpt \\
        dataset=aedat4 dataset.path=recording.aedat4 dataset.subsample=2
    evdepth-infer run_id=0123456789abcdef data_path=/data/seqs png_every=25   # the run's checkpoint
    evdepth-infer ckpt=net.pt dataset=synthetic_street max_sequences=1 +live=true   # and a Rerun viewer

The network (``model`` group) gets the weights of ``ckpt`` (a Lightning checkpoint of ``evdepth-train`` or a
plain state_dict) or of the checkpoint artifact of MLflow run ``run_id``, as in ``evdepth-eval``. It runs
over the ``split`` of the cached ``dataset`` (converted or generated on first use; a recording's own split
by default) or over ``data_path``, with or without ground truth, bin by bin as in evaluation
(:mod:`evdepth.infer.loop`). Per sequence it writes ``videos/<name>.mp4`` (a frame per bin) and
``frames/<name>/bin_XXXXXX.png`` (every ``png_every``-th bin) into the Hydra run dir, and ``infer.json``
(the files, bins/s, the real-time factor). ``+live=true`` streams the same frames to a Rerun viewer
(:mod:`evdepth.infer.live`). When the checkpoint belongs to an MLflow run (``run_id``, or the ``run.json``
of ``evdepth-train`` next to it) and ``log_to_run`` is set, the outputs are logged into it under ``infer/``.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from evdepth.apps.cli import cli_errors, stop_on_sigterm
from evdepth.apps.eval import checkpoint_run, resolve_device
from evdepth.checks import check_int
from evdepth.components import build_backend, build_net
from evdepth.data.format import SequenceFile
from evdepth.data.selection import select_sequence_files
from evdepth.errors import input_error
from evdepth.eval.evaluate import sequence_name
from evdepth.eval.result_report import write_json
from evdepth.eval.weights import load_weights
from evdepth.infer.live import RerunStream, import_rerun
from evdepth.infer.loop import (
    InferenceSettings,
    SequenceInference,
    infer_sequence,
    prepare_backend,
)

APP = "evdepth-infer"
RESULT_FILE = "infer.json"
#: Artifact folder of the outputs in the checkpoint's MLflow run.
ARTIFACT_DIR = "infer"


def resolve_checkpoint(cfg: DictConfig, run_dir: Path) -> tuple[Path, str | None, str | None]:
    """(checkpoint file, tracking URI, run id) of ``ckpt=`` or ``run_id=`` (exactly one of them)."""
    if (cfg.ckpt is None) == (cfg.run_id is None):
        raise input_error(
            APP,
            "ckpt / run_id",
            "exactly one of ckpt=<file> or run_id=<run id>",
            f"ckpt={cfg.ckpt!r}, run_id={cfg.run_id!r}",
        )
    if cfg.run_id is not None:
        from evdepth.eval.runs import download_run_checkpoint, resolve_tracking_uri

        tracking_uri, run_id = resolve_tracking_uri(cfg.tracking_uri), str(cfg.run_id)
        ckpt = download_run_checkpoint(run_id, tracking_uri, run_dir / "checkpoint", cfg.ckpt_artifact)
        return ckpt, tracking_uri, run_id
    ckpt = Path(str(cfg.ckpt)).expanduser()
    if not ckpt.is_file():
        raise input_error("ckpt", "ckpt", "an existing checkpoint file", f"'{ckpt}' does not exist")
    found = checkpoint_run(ckpt)
    if found is None:
        return ckpt, None, None
    tracking_uri, run_id = found
    return ckpt, str(cfg.tracking_uri) if cfg.tracking_uri is not None else tracking_uri, run_id


def sequence_files(cfg: DictConfig) -> tuple[list[Path], str]:
    """The sequence files to run on and where they come from: ``data_path``, else the ``split`` of the
    cached ``dataset``, as ``evdepth-eval`` selects its held-out files
    (:func:`~evdepth.data.selection.select_sequence_files`)."""
    check_int(APP, "max_sequences", cfg.max_sequences, low=1, allow_none=True)
    if cfg.data_path is None and cfg.get("dataset") is None:
        raise input_error(
            APP,
            "dataset / data_path",
            "the data to run on: dataset=<name> (e.g. dataset=aedat4 dataset.path=<recording.aedat4>) "
            "or data_path=<sequence .h5 or folder>",
            "neither (a checkpoint records no data)",
        )
    files, source = select_sequence_files(
        cfg.data_path,
        str(cfg.split),
        cfg.get("dataset"),
        cfg.cache_root,
        num_workers=cfg.num_workers,
        progress=cfg.progress,
    )
    if cfg.max_sequences is not None:
        files = files[: cfg.max_sequences]
    return files, source


def output_names(files: list[Path]) -> list[str]:
    """Each file's name in captions and output paths: the recording's (:func:`sequence_name`) where those
    are unique, else the file names (``seq_0000``, ...)."""
    names = []
    for f in files:
        with SequenceFile(f, check="index") as sf:
            names.append(sequence_name(sf))
    return names if len(set(names)) == len(names) else [f.stem for f in files]


def settings_of(cfg: DictConfig) -> InferenceSettings:
    """The :class:`InferenceSettings` of the config (each value checked, naming its key)."""
    return InferenceSettings(
        window=cfg.loss.window,
        min_events=cfg.min_events_per_bin,
        max_bins=cfg.max_bins,
        png_every=cfg.png_every,
        scale=cfg.render.scale,
        near_depth=cfg.render.near_depth,
        near_percentile=cfg.render.near_percentile,
        fps=cfg.video.fps,
        codec=cfg.video.codec,
    )


def _live_stream(cfg: DictConfig) -> RerunStream | None:
    live = cfg.get("live", False)
    if not isinstance(live, bool):
        raise input_error(APP, "live", "true or false", repr(live))
    if not live:
        return None
    import_rerun()  # the clear error before any work when the SDK is missing
    save = cfg.rerun.save
    return RerunStream(
        str(cfg.rerun.application_id),
        save=None if save is None else Path(str(save)).expanduser(),
        connect=cfg.rerun.connect,
    )


def run(cfg: DictConfig, run_dir: Path) -> dict:
    """Infer as configured; returns the JSON document written to ``run_dir / infer.json``."""
    settings = settings_of(cfg)
    ckpt, tracking_uri, run_id = resolve_checkpoint(cfg, run_dir)
    if cfg.threads is not None:
        torch.set_num_threads(check_int(APP, "threads", cfg.threads, low=1))
    device = resolve_device(str(cfg.device))
    net = build_net(cfg.model)
    stored = load_weights(net, ckpt)
    files, source = sequence_files(cfg)
    backend = build_backend(cfg.backend, cfg.loss.motion)
    live = _live_stream(cfg)
    net = net.to(device).eval()
    prepare_backend(backend, device)  # the kernel's first call builds or loads its op: not in the bins/s
    results: list[SequenceInference] = []
    try:
        names = output_names(files)
        for f, name in zip(files, names, strict=True):
            with SequenceFile(f) as sf:
                results.append(
                    infer_sequence(
                        net,
                        sf,
                        backend,
                        run_dir,
                        settings,
                        device=device,
                        name=name,
                        live=live,
                        progress=cfg.progress,
                    )
                )
    finally:
        if live is not None:
            live.close()
    n_bins = sum(r.n_bins for r in results)
    seconds = sum(r.seconds for r in results)
    bins_per_s = n_bins / seconds if seconds > 0 else float("inf")
    document = {
        "checkpoint": str(ckpt),
        "run_id": run_id,
        "global_step": stored.global_step,
        "data": source,
        "backend": cfg.backend.name,
        "device": str(device),
        "threads": torch.get_num_threads(),
        "n_bins": n_bins,
        "seconds": seconds,
        "bins_per_s": bins_per_s,
        "real_time_factor": min(r.real_time_factor for r in results),
        "sequences": [r.as_dict() for r in results],
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    logged = run_id is not None and bool(cfg.log_to_run)
    document["logged_to_run"] = logged
    json_path = write_json(run_dir / RESULT_FILE, document)
    if logged:
        from mlflow.tracking import MlflowClient

        client = MlflowClient(tracking_uri)
        for folder in {r.video.parent for r in results} | {p.parent.parent for r in results for p in r.pngs}:
            client.log_artifacts(run_id, str(folder), f"{ARTIFACT_DIR}/{folder.name}")
        client.log_artifact(run_id, str(json_path), ARTIFACT_DIR)
    return document


@hydra.main(version_base="1.3", config_path="pkg://evdepth.conf", config_name="infer")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with cli_errors(APP), stop_on_sigterm():
        document = run(cfg, run_dir)
    print(
        f"checkpoint: {document['checkpoint']}"
        + (f" (MLflow run {document['run_id']})" if document["run_id"] else "")
        + (", outputs logged into the run" if document["logged_to_run"] else "")
    )
    print(f"data: {document['data']}, {len(document['sequences'])} sequences")
    for seq in document["sequences"]:
        print(
            f"  {seq['name']}: {seq['n_bins']} bins, {seq['bins_per_s']:.1f} bins/s "
            f"({seq['real_time_factor']:.2f}x real time at {seq['bin_duration'] * 1e3:g} ms bins), "
            f"video {seq['video']}, {len(seq['pngs'])} PNGs"
        )
    print(
        f"{document['n_bins']} bins at {document['bins_per_s']:.1f} bins/s "
        f"on {document['device']} ({document['threads']} threads); results: {run_dir / 'infer.json'}"
    )
