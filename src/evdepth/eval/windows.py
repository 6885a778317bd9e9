"""The network over one sequence file, window by window: the loop evaluation and inference share.

A sequence of n bins is read in windows of ``window`` bins that tile it from bin 0 (the last one may be
shorter) with :func:`~evdepth.data.clips.read_clip`; the network runs bin by bin on each window's count
frames from a zero state (``net.reset()`` before the first window and after the last), its hidden state
carried across windows, exactly as it would online. Each window comes out as a :class:`NetworkWindow`:
the clip, the depths and poses, and the window's events collated for the CM op, from which
:meth:`NetworkWindow.flows` gives the flows (``window_flows``) and :meth:`NetworkWindow.iwe` the image of
warped events (``warp_window``).

Used by :func:`evdepth.eval.evaluate.evaluate_sequences` (scores) and :mod:`evdepth.infer` (video).
No gradients are taken; the caller puts the network in eval mode on ``device``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch
from torch import nn

from evdepth.data.clips import read_clip
from evdepth.data.format import SequenceFile
from evdepth.events.batch import EventBatch, collate_events
from evdepth.events.clip import Clip
from evdepth.loss.window import warp_window, window_flows


@dataclass
class NetworkWindow:
    """One window of bins ``start .. stop - 1`` (T = stop - start) and what the network made of it.

    - ``index``: the window's number in the sequence (0, 1, ...);
    - ``clip``: the bins' events, count frames (T, 2, H, W) and the GT that was asked for;
    - ``depth`` (T, 1, H, W): depth at edges start + 1 .. stop (scene units); ``pose`` (T, 6), edge j + 1 ->
      edge j (docs/design.md §5);
    - ``K`` (3, 3) intrinsics [px] and ``events`` (the window's events, B = 1, bins relative to ``start``),
      both on the network's device in its dtype.
    """

    index: int
    start: int
    stop: int
    clip: Clip
    depth: torch.Tensor
    pose: torch.Tensor
    K: torch.Tensor
    events: EventBatch

    @property
    def n_bins(self) -> int:
        return self.stop - self.start

    def flows(self) -> torch.Tensor:
        """(1, T, 2, H, W) flow of each bin [px/bin] from the predicted depth and pose."""
        return window_flows(self.depth[None], self.pose[None], self.K[None])

    def iwe(self, backend: object, flows: torch.Tensor) -> torch.Tensor:
        """(2, T + 1, H, W) image of the window's events warped through ``flows`` (1, T, 2, H, W) to every
        edge of the window, with base = T so that every event contributes to every reference; zeros
        when the window has no events (every bin empty)."""
        T = self.n_bins
        if len(self.events) == 0:
            H, W = self.clip.height, self.clip.width
            return flows.new_zeros((2, T + 1, H, W))
        return warp_window(flows, self.events, backend, T)[0][0]


@torch.no_grad()
def network_windows(
    net: nn.Module,
    sequence: SequenceFile,
    window: int,
    *,
    n_bins: int | None = None,
    gt_fields: Sequence[str] = (),
    min_events: int,
    device: torch.device,
    dtype: torch.dtype,
) -> Iterator[NetworkWindow]:
    """Run ``net`` over bins 0 .. ``n_bins`` - 1 of ``sequence`` (all by default), yielding each window.

    Args:
        net: the recurrent network (call ``net(frame)`` -> (depth (1, 1, H, W), pose (1, 6)) and ``reset``),
            already on ``device`` and in eval mode.
        sequence: an open sequence file.
        window: bins per window (T); the last window holds what is left.
        n_bins: how many bins to run (at most the file's).
        gt_fields: GT fields to read into each clip (absent ones are simply missing).
        min_events: the empty-bin threshold (docs/design.md §2) of the frames and the collated events.
        device, dtype: where and in which float type the network runs.
    """
    n = sequence.n_bins if n_bins is None else min(n_bins, sequence.n_bins)
    K = torch.as_tensor(sequence.K, dtype=dtype, device=device)
    net.reset()
    try:
        for w, start in enumerate(range(0, n, window)):
            stop = min(start + window, n)
            clip = read_clip(sequence, start, stop, gt_fields=gt_fields, min_events=min_events)
            frames = torch.from_numpy(clip.frames).to(device=device, dtype=dtype)
            outputs = [net(frames[j : j + 1]) for j in range(stop - start)]
            depth = torch.cat([d for d, _ in outputs])
            pose = torch.cat([p for _, p in outputs])
            events = collate_events([clip.events], min_events=min_events, dtype=dtype).to(device)
            yield NetworkWindow(w, start, stop, clip, depth, pose, K, events)
    finally:
        net.reset()
