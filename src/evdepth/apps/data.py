"""``evdepth-data``: generate (or reuse) the cached dataset of the ``dataset`` config and preview it.

Examples::

    evdepth-data                                         # the default synthetic dataset
    evdepth-data dataset=synthetic_checker dataset.splits.train=4
    evdepth-data cache_root=/scratch/evdepth preview.sequences=4
    evdepth-data dataset=mvsec dataset.root=/data/mvsec  # convert a real dataset once, then preview it

The preview, in the Hydra run dir under ``preview/``: for the first ``preview.sequences`` sequences of
``preview.split`` and ``preview.bins`` evenly spaced bins j of each, the event count frame of bin j
(positive red, negative blue), the GT depth at its end edge j + 1 (inverse depth, magma) and the GT
flow of bin j (Middlebury wheel), one PNG each, plus one ``seqXXXX.png`` grid per sequence
(rows = bins; columns = events, depth, flow; each panel titled, with the event colours, a depth colour bar
in metres and the flow wheel in px/bin beside them: :mod:`evdepth.panels`). Colour scales are shared within
a sequence.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from evdepth.apps.cli import cli_errors, stop_on_sigterm
from evdepth.checks import check_int
from evdepth.data.cache import CachedDataset, ensure_dataset
from evdepth.data.clips import read_clip
from evdepth.data.format import SequenceFile
from evdepth.errors import input_error
from evdepth.panels import Keys, Panel, labelled_grid
from evdepth.viz import depth_rgb, events_rgb, flow_rgb, save_png


def preview_panels(sf: SequenceFile, bins: int, min_events: int) -> tuple[list[int], list[list[Panel]], Keys]:
    """The bins previewed of one sequence file, their titled panels (a row per bin: events, GT depth, GT flow
    where the file has them) and the keys at the scales drawn.

    The count frames are the network's input (:func:`~evdepth.data.clips.read_clip`: remapped from raw
    pixels for recorded data). In a file with sparse GT depth the bins are chosen among those whose end
    edge has a GT frame.
    """
    candidates = np.arange(sf.n_bins)
    if sf.depth_edges is not None and np.any(sf.depth_edges >= 1):
        candidates = sf.depth_edges[sf.depth_edges >= 1] - 1
    picks = np.linspace(0, len(candidates) - 1, num=min(bins, len(candidates))).round().astype(int)
    chosen = [int(j) for j in np.unique(candidates[picks])]
    frames, depths, flows = [], [], []
    for j in chosen:
        clip = read_clip(sf, j, j + 1, gt_fields=("depth", "flow"), min_events=min_events)
        frames.append(clip.frames[0])
        depths.append(clip.depth[1] if clip.depth is not None else None)
        flows.append(clip.flow[0] if clip.flow is not None else None)
    # One colour scale per sequence, so the bins of a preview are comparable.
    count_max = max(float(np.percentile(f[f > 0], 99)) if np.any(f > 0) else 1.0 for f in frames)
    valid = [d[d > 0] for d in depths if d is not None and np.any(d > 0)]
    min_depth = float(np.percentile(np.concatenate(valid), 1)) if valid else None
    mags = [np.hypot(*f) for f in flows if f is not None]
    flow_max = max((float(np.percentile(m[m > 0], 99)) for m in mags if np.any(m > 0)), default=None)

    rows = []
    for j, frame, depth, flow in zip(chosen, frames, depths, flows, strict=True):
        row = [Panel(f"events of bin {j}", events_rgb(frame, max_count=count_max))]
        if depth is not None:
            row.append(Panel(f"GT depth at edge {j + 1}", depth_rgb(depth, min_depth=min_depth)))
        if flow is not None:
            row.append(Panel(f"GT flow of bin {j}", flow_rgb(flow, max_flow=flow_max)))
        rows.append(row)
    # The keys at the scales drawn (depth_rgb / flow_rgb fall back to 1 where every value is 0 or invalid).
    keys = Keys(
        events=True,
        min_depth=(1.0 if min_depth is None else min_depth) if any(d is not None for d in depths) else None,
        max_flow=(1.0 if flow_max is None else flow_max) if mags else None,
    )
    return chosen, rows, keys


def preview_sequence(
    sf: SequenceFile, bins: int, min_events: int, out_dir: Path, stem: str, scale: int
) -> list[Path]:
    """Write the preview PNGs of one sequence file (:func:`preview_panels`: one PNG per panel, enlarged
    ``scale`` x, and the labelled grid ``<stem>.png``); returns the paths written (grid last)."""
    chosen, rows, keys = preview_panels(sf, bins, min_events)
    written = []
    for j, row in zip(chosen, rows, strict=True):
        for kind, panel in zip(("events", "depth", "flow"), row, strict=False):
            written.append(save_png(out_dir / f"{stem}_bin{j:04d}_{kind}.png", panel.image, scale=scale))
    written.append(save_png(out_dir / f"{stem}.png", labelled_grid(rows, keys, title=sf.path.name)))
    return written


def run(cfg: DictConfig, run_dir: Path) -> tuple[CachedDataset, list[Path]]:
    """Generate / reuse the dataset of ``cfg.dataset`` and write the preview under ``run_dir/preview``."""
    cached = ensure_dataset(cfg.dataset, cfg.cache_root, num_workers=cfg.num_workers, progress=cfg.progress)
    p = cfg.preview
    if p.split not in cached.files:
        raise input_error("preview.split", "split", f"one of {sorted(cached.files)}", repr(p.split))
    for key in ("sequences", "bins", "scale"):
        check_int(f"preview.{key}", key, p[key], low=1)
    out_dir = run_dir / "preview"
    written = []
    for i, path in enumerate(cached.files[p.split][: p.sequences]):
        with SequenceFile(path) as sf:
            written += preview_sequence(
                sf, p.bins, cfg.dataset.min_events_per_bin, out_dir, f"{p.split}_seq{i:04d}", p.scale
            )
    return cached, written


@hydra.main(version_base="1.3", config_path="pkg://evdepth.conf", config_name="data")
def main(cfg: DictConfig) -> None:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    with cli_errors("evdepth-data"), stop_on_sigterm():
        cached, written = run(cfg, run_dir)
    counts = {s: len(f) for s, f in cached.files.items()}
    n_events = sum(e["n_events"] for s in cached.manifest["splits"].values() for e in s)
    status = f"generated {cached.generated} sequences" if cached.generated else "reused the cache"
    print(f"dataset {cfg.dataset.name} ({status}): {cached.root}")
    print(f"  sequences per split: {counts}; manifest: {cached.root / 'manifest.json'}")
    print(f"  events in the cache: {n_events}; run dir (config, log): {run_dir}")
    if written:
        print(f"preview ({len(written)} PNGs): {written[0].parent}")
        for path in written:
            if path.stem.split("_")[-1] not in ("events", "depth", "flow"):
                print(f"  {path}")
