"""Read a clip — events, count frames, ground truth — of bins [start, stop) from a sequence file.

The one reader of training slices (:class:`~evdepth.data.datamodule.ClipDataset`), stream windows
(:class:`~evdepth.data.stream.EventStream`), held-out evaluation (:mod:`evdepth.eval.evaluate`) and the
reading benchmarks. The file's events were validated when it was opened (or written), so the clip is built
without re-checking their times (:func:`~evdepth.events.clip.make_clip` with ``check_events=False``).
"""

from __future__ import annotations

from collections.abc import Sequence

from evdepth.data.format import SequenceFile
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN
from evdepth.events.clip import Clip, make_clip
from evdepth.events.sequence import CLIP_GT_FIELDS


def read_clip(
    sequence: SequenceFile,
    start: int,
    stop: int,
    *,
    gt_fields: Sequence[str] = CLIP_GT_FIELDS,
    min_events: int = MIN_EVENTS_PER_BIN,
) -> Clip:
    """The :class:`Clip` of bins ``start .. stop - 1`` of ``sequence``.

    Args:
        sequence: an open sequence file.
        start, stop: the bin range, ``0 <= start <= stop <= n_bins`` (a clear error otherwise).
        gt_fields: GT to read, among the clip fields (:data:`~evdepth.events.sequence.CLIP_GT_FIELDS`); a
            field the file does not have is simply absent from the clip. GT flows are the bulk of a file:
            read them only where they are used.
        min_events: empty-bin threshold of the count frames (docs/design.md §2).

    Returns:
        The clip with ``t_edges`` (stop - start + 1,) [s], the bins' events, frames and the GT read.
    """
    gt = sequence.read_gt(start, stop, tuple(gt_fields))
    return make_clip(
        sequence.read_bins(start, stop),
        sequence.K,
        sequence.height,
        sequence.width,
        min_events,
        check_events=False,
        t_edges=sequence.t_edges[start : stop + 1],
        **gt,
    )
