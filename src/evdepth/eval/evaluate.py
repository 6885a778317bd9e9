"""Evaluate the recurrent depth/pose network on held-out sequence files (docs/design.md §8).

For every sequence the network runs bin by bin from a zero state (no gradients), exactly as it would online
(:func:`~evdepth.eval.windows.network_windows`, the loop inference shares):

- **Depth** (Table 1): at every bin j whose end edge j + 1 has GT depth,
  :func:`~evdepth.eval.depth_metrics.depth_metrics` of the predicted depth vs ``gt/depth[j + 1]``, with the
  pixels of the count frame of bin j (the network's input; zero for an empty bin) as the event mask; the
  constant-depth baseline (:func:`~evdepth.eval.depth_metrics.constant_depth_baseline`) on the same frames.
  An edge whose GT depth is all zero (no GT frame there: real datasets have GT at only some edges) is not
  scored and counts in ``n_skipped``, never as a frame.
- **Disparity** (Table 2, DSEC): where a focal length x baseline is known (``settings.focal_baseline``, or
  the file's provenance attribute ``focal_baseline``), the same frames in the disparity domain
  (:class:`~evdepth.eval.disparity_metrics.DisparityAccumulator`: per-frame median, ``approx`` ratio, one
  ``best`` factor for the whole set).
- **CM loss and RSAT** per loss window of ``window`` consecutive bins (windows tile the sequence from bin 0;
  a trailing partial window is used for depth only, since both figures depend on T): the flow of each bin is
  ``flow_from_depth_pose(depth, pose, K)`` (docs/design.md §5), events are warped with ``backend`` (§3),
  ``cm_loss`` with the given ``base`` and ``rsat`` (base = T, §4). The baseline is the same with zero
  flow (RSAT 1 by definition); where the file has GT flow, the same figures with the GT flow are reported as
  ``reference`` (what a perfect motion estimate scores). Windows without events are skipped.

- **Per-city fixed scales** (Table 2, the authors' evaluation): with ``city_scales`` = {name prefix: factor},
  every disparity frame of a sequence whose name starts with a prefix (the longest) is also scored with
  that fixed factor (keys ``disp_city_*``, ``disp_city_scale`` = the mean factor over frames).

Every figure is a mean over frames (depth) or windows (CM, RSAT) of all sequences (pooled); the depth
figures are also kept per sequence (``per_sequence``: Table 1 has one column group per sequence), named by
the file's provenance ``recording`` (or ``sequence``), else the file name.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from evdepth.backends import CMBackend
from evdepth.checks import check_positive
from evdepth.data.format import SequenceFile
from evdepth.errors import input_error
from evdepth.eval.depth_metrics import (
    MetricAccumulator,
    constant_depth_baseline,
    depth_metrics,
    median_scale,
)
from evdepth.eval.disparity_metrics import DisparityAccumulator, disparity_metrics, disparity_pair
from evdepth.eval.images import WindowPictures
from evdepth.eval.protocol import EvalSettings
from evdepth.eval.windows import network_windows
from evdepth.events.batch import EventBatch
from evdepth.loss.window import warp_window, window_cm, window_rsat

#: Provenance attribute of a sequence file (docs/design.md §9) holding focal length [px] x baseline [m].
FOCAL_BASELINE_ATTR = "focal_baseline"
#: Called with (file index, edge index, (H, W) predicted depth) for every predicted depth map.
DepthCallback = Callable[[int, int, np.ndarray], None]


@dataclass
class EvalResult:
    """Outcome of :func:`evaluate_sequences`.

    - ``metrics``: the network's dataset means: depth metrics (``mae_10_events``, ..., ``scale``),
      ``cm_loss`` and ``rsat``;
    - ``baseline``: the same keys for the constant-depth prediction and the zero flow (no ``scale``);
    - ``reference``: ``cm_loss`` and ``rsat`` with the GT flow (empty without GT flow);
    - ``images``: ``"seq<k>_w<window>_<kind>"`` -> (H, W, 3) uint8 RGB (kinds: :mod:`evdepth.eval.images`);
    - ``n_frames``: frames (edges) with GT depth that were scored; ``n_skipped``: edges without GT depth
      (all zero), not scored; ``n_disparity_frames``: frames also scored as disparity;
      ``n_windows``: complete windows with events scored for CM / RSAT;
    - ``counts``: per depth-metric key, the number of frames it averages (e.g. frames with events);
    - ``notes``: warnings about the figures (e.g. a best disparity scale at the end of its grid);
    - ``per_sequence`` / ``per_sequence_baseline``: sequence name -> its depth-metric means (model /
      constant depth), in file order; ``per_sequence_frames``: the frames each averages.
    """

    metrics: dict[str, float]
    baseline: dict[str, float]
    images: dict[str, np.ndarray]
    n_frames: int
    reference: dict[str, float] = field(default_factory=dict)
    n_skipped: int = 0
    n_windows: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    n_disparity_frames: int = 0
    notes: list[str] = field(default_factory=list)
    per_sequence: dict[str, dict[str, float]] = field(default_factory=dict)
    per_sequence_baseline: dict[str, dict[str, float]] = field(default_factory=dict)
    per_sequence_frames: dict[str, int] = field(default_factory=dict)


def _window_motion_figures(
    backend: CMBackend, events: EventBatch, flows: torch.Tensor, base: int
) -> dict[str, float]:
    """CM loss (with ``base``) and RSAT (base = T) of one window's flows (1, T, 2, H, W)."""
    return {
        "cm_loss": float(window_cm(flows, events, backend, base)),
        "rsat": float(window_rsat(flows, events, backend).mean()),
    }


def _window_pictures(
    backend: object,
    events: EventBatch,
    frames: np.ndarray,
    flows: torch.Tensor,
    gt_flows: torch.Tensor | None,
    depth: np.ndarray,
    gt_depth: np.ndarray | None,
) -> dict[str, np.ndarray]:
    """Images of one window: IWEs at the middle reference, with base = T so every event contributes."""
    T = int(flows.shape[1])
    ref = T // 2

    def iwe(f: torch.Tensor) -> np.ndarray:
        return warp_window(f, events, backend, T)[0][0, :, ref].cpu().numpy()

    if gt_depth is not None and np.any(gt_depth > 0):
        valid = gt_depth > 0
        depth = depth * median_scale(depth, gt_depth, valid)
    pictures = WindowPictures(
        events=frames.sum(axis=0),
        iwe_pred=iwe(flows),
        depth_pred=depth,
        flow_pred=flows[0, -1].cpu().numpy(),
        iwe_gt=None if gt_flows is None else iwe(gt_flows),
        depth_gt=gt_depth,
        flow_gt=None if gt_flows is None else gt_flows[0, -1].cpu().numpy(),
    )
    return pictures.render()


def _focal_baselines(sequences: Sequence[SequenceFile], focal_baseline: float | None) -> list[float | None]:
    """Per file: ``focal_baseline`` if given, else the file's provenance attribute.

    None means no disparity for that file: the attribute is absent, or null (the converters write null for a
    monocular recording: MVSEC's left camera alone, UZH-FPV, AEDAT4).
    """
    if focal_baseline is not None:
        return [check_positive("evaluate_sequences", "focal_baseline", focal_baseline)] * len(sequences)
    return [
        None
        if sf.attrs.get(FOCAL_BASELINE_ATTR) is None
        else check_positive(str(sf.path), f"provenance/{FOCAL_BASELINE_ATTR}", sf.attrs[FOCAL_BASELINE_ATTR])
        for sf in sequences
    ]


#: Provenance attributes naming a sequence file's recording, in order of preference.
SEQUENCE_NAME_ATTRS = ("recording", "sequence")


def sequence_name(sequence: SequenceFile) -> str:
    """The recording a sequence file holds: its provenance ``recording`` / ``sequence``, else its stem."""
    for key in SEQUENCE_NAME_ATTRS:
        value = sequence.attrs.get(key)
        if isinstance(value, str) and value.strip():
            return value.strip()
    return sequence.path.stem


def sequence_names(sequences: Sequence[SequenceFile]) -> list[str]:
    """One distinct :func:`sequence_name` per file (a repeated name gets `` #2``, `` #3``, ...)."""
    names: list[str] = []
    for sf in sequences:
        name = sequence_name(sf)
        base, n = name, 1
        while name in names:
            n += 1
            name = f"{base} #{n}"
        names.append(name)
    return names


def city_scale_of(name: str, city_scales: Mapping[str, float]) -> float:
    """The fixed disparity factor of sequence ``name``: that of the longest prefix in ``city_scales``.

    Raises:
        EvdepthInputError: no prefix matches ``name``, or a factor is not positive.
    """
    matches = [prefix for prefix in city_scales if name.startswith(str(prefix))]
    if not matches:
        expected = f"a sequence name starting with one of {sorted(city_scales)}"
        raise input_error("disparity.city_scales", name, expected, repr(name))
    prefix = max(matches, key=len)
    return check_positive("disparity.city_scales", str(prefix), city_scales[prefix])


def _best_scale_notes(accumulators: dict[str, DisparityAccumulator]) -> list[str]:
    notes = []
    for who, acc in accumulators.items():
        best = acc.best()
        if best is not None and best.at_grid_edge:
            notes.append(
                f"{who}: the best disparity scale {best.scale:.6g} lies at an end of the grid "
                f"[{best.grid.low:g}, {best.grid.high:g}]: widen disparity.best_grid"
            )
    return notes


def _independent_copy(net: nn.Module) -> nn.Module:
    """A deep copy of ``net`` that also works mid-TBPTT.

    A recurrent state that still carries an autograd graph (a non-leaf tensor attribute) cannot be
    deep-copied; the copy gets it detached instead (it is reset before use anyway). Parameters and buffers
    are copied.
    """
    memo = {}
    for module in net.modules():
        for value in vars(module).values():
            if isinstance(value, torch.Tensor) and not value.is_leaf:
                memo[id(value)] = value.detach()
    return copy.deepcopy(net, memo)


def _resolve_backend(backend: object) -> object:
    if isinstance(backend, str):
        from evdepth.backends import get_backend

        return get_backend(backend)
    if not hasattr(backend, "warp_splat"):
        raise input_error(
            "evaluate_sequences",
            "backend",
            "a CM backend (with warp_splat) or its name",
            type(backend).__name__,
        )
    return backend


@torch.no_grad()
def evaluate_sequences(
    net: nn.Module,
    files: Sequence[str | os.PathLike],
    backend: object,
    settings: EvalSettings,
    *,
    device: str | torch.device = "cpu",
    on_depth: DepthCallback | None = None,
    progress: bool = True,
) -> EvalResult:
    """Run ``net`` over every sequence in ``files`` and score it as ``settings`` say (module docstring).

    Args:
        net: a :class:`~evdepth.model.DepthPoseNet` (or any module with its call / ``reset`` interface). It is
            deep-copied, so the caller's network keeps its hidden state, mode and device.
        files: sequence files (:mod:`evdepth.data.format`); all are opened and validated before any work.
        backend: a CM backend object or its name (``naive``, ``batched``, ``kernel``).
        settings: how to score (:class:`~evdepth.eval.protocol.EvalSettings`: the loss window, bins,
            empty-bin threshold, pictures, cutoffs, disparity modes).
        device: where the network and the CM op run.
        on_depth: called with (file index, edge, (H, W) depth) for every predicted depth (edge j + 1 for bin
            j), e.g. to write a benchmark submission.
        progress: show a tqdm bar over bins.

    Raises:
        EvdepthInputError: a missing or malformed file, a bad argument.
    """
    window, base, max_bins = settings.window, settings.base, settings.max_bins
    image_every, max_image_windows = settings.image_every, settings.max_image_windows
    cutoffs, max_depth, city_scales = settings.cutoffs, settings.max_depth, settings.city_scales
    disparity = (settings.disparity_scales, settings.best_grid, settings.disparity_ratio)
    stereo = DisparityAccumulator(*disparity)
    stereo_base = DisparityAccumulator(*disparity, constant=True)
    files = [Path(f) for f in files]
    if not files:
        raise input_error("evaluate_sequences", "files", "at least one sequence file", "none")
    backend = _resolve_backend(backend)
    device = torch.device(device)
    sequences: list[SequenceFile] = []
    try:
        for f in files:
            sequences.append(SequenceFile(f))
    except BaseException:
        for sf in sequences:
            sf.close()
        raise
    focal_baselines = _focal_baselines(sequences, settings.focal_baseline)
    names = sequence_names(sequences)
    city_factors = [
        None if city_scales is None or fb is None else city_scale_of(name, city_scales)
        for name, fb in zip(names, focal_baselines, strict=True)
    ]
    city_acc = MetricAccumulator()
    per_sequence = {name: (MetricAccumulator(), MetricAccumulator()) for name in names}
    net = _independent_copy(net).to(device).eval()
    dtype = next(net.parameters(), torch.zeros((), dtype=torch.float32)).dtype

    depth_acc, depth_base = MetricAccumulator(), MetricAccumulator()
    motion_acc, motion_base, motion_ref = MetricAccumulator(), MetricAccumulator(), MetricAccumulator()
    images: dict[str, np.ndarray] = {}
    image_windows = 0
    n_bins = [sf.n_bins if max_bins is None else min(max_bins, sf.n_bins) for sf in sequences]
    bar = tqdm(total=sum(n_bins), desc="evaluating", unit="bin", disable=not progress)
    try:
        for k, (sf, n) in enumerate(zip(sequences, n_bins, strict=True)):
            fb = focal_baselines[k]
            seq_acc, seq_base = per_sequence[names[k]]
            # Pictures: the middle window of every group of image_every (past the warm-up of the recurrent
            # state), or the last complete window of a sequence shorter than that.
            image_offset = None if image_every is None else min(image_every // 2, max(n // window - 1, 0))
            windows = network_windows(
                net,
                sf,
                window,
                n_bins=n,
                gt_fields=("depth", "flow"),
                min_events=settings.min_events,
                device=device,
                dtype=dtype,
            )
            for win in windows:
                w, start, stop, clip, depth = win.index, win.start, win.stop, win.clip, win.depth
                frames = clip.frames
                depth_np = depth[:, 0].cpu().numpy().astype(np.float64)
                if on_depth is not None:
                    for j in range(stop - start):
                        on_depth(k, start + j + 1, depth_np[j])
                if clip.depth is not None:
                    for j in range(stop - start):
                        gt_depth = clip.depth[j + 1]
                        if not np.any(gt_depth > 0):  # no GT frame at this edge
                            depth_acc.add({})
                            seq_acc.add({})
                            continue
                        args = (gt_depth, frames[j], cutoffs, max_depth)
                        scores = depth_metrics(depth_np[j], *args)
                        baseline_scores = constant_depth_baseline(*args)
                        depth_acc.add(scores)
                        depth_base.add(baseline_scores)
                        seq_acc.add(scores)
                        seq_base.add(baseline_scores)
                        if fb is not None and scores:
                            stereo.add(depth_np[j], gt_depth, fb)
                            stereo_base.add(depth_np[j], gt_depth, fb)
                            if city_factors[k] is not None:
                                pred, gt = disparity_pair(depth_np[j], gt_depth, fb)
                                city = disparity_metrics(
                                    pred[None], gt[None], scale="approx", ratio=city_factors[k]
                                )
                                city_acc.add({f"disp_city_{key}": v for key, v in city.items()})
                bar.update(stop - start)
                batch = win.events
                if stop - start < window or len(batch) == 0:
                    continue
                flows = win.flows()  # (1, T, 2, H, W)
                motion_acc.add(_window_motion_figures(backend, batch, flows, base))
                zero = torch.zeros_like(flows)
                motion_base.add({"cm_loss": float(window_cm(zero, batch, backend, base)), "rsat": 1.0})
                gt_flows = None
                if clip.flow is not None:
                    gt_flows = torch.as_tensor(clip.flow, dtype=dtype, device=device)[None]
                    motion_ref.add(_window_motion_figures(backend, batch, gt_flows, base))
                picked = image_every is not None and w % image_every == image_offset
                if picked and image_windows < max_image_windows:
                    image_windows += 1
                    gt_depth = None if clip.depth is None else clip.depth[-1].astype(np.float64)
                    pictures = _window_pictures(
                        backend, batch, frames, flows, gt_flows, depth_np[-1], gt_depth
                    )
                    for kind, img in pictures.items():
                        images[f"seq{k:03d}_w{w:04d}_{kind}"] = img
    finally:
        bar.close()
        for sf in sequences:
            sf.close()
    return EvalResult(
        metrics={**depth_acc.mean(), **stereo.mean(), **city_acc.mean(), **motion_acc.mean()},
        baseline={**depth_base.mean(), **stereo_base.mean(), **motion_base.mean()},
        images=images,
        n_frames=depth_acc.frames,
        reference=motion_ref.mean(),
        n_skipped=depth_acc.skipped,
        n_windows=motion_acc.frames,
        counts=depth_acc.counts(),
        n_disparity_frames=stereo.frames,
        notes=_best_scale_notes({"model": stereo, "constant depth": stereo_base}),
        per_sequence={name: acc.mean() for name, (acc, _) in per_sequence.items() if acc.frames},
        per_sequence_baseline={name: base.mean() for name, (_, base) in per_sequence.items() if base.frames},
        per_sequence_frames={name: acc.frames for name, (acc, _) in per_sequence.items() if acc.frames},
    )
