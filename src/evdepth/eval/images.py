"""The pictures of one evaluated loss window, as RGB uint8 images (H, W, 3), built from :mod:`evdepth.viz`.

Per window: the accumulated events (``events``), the image of events warped by the predicted flow to one
reference time (``iwe_pred``, and ``iwe_gt`` with the GT flow when it exists), the median-scaled predicted
depth (``depth_pred``) next to the GT depth (``depth_gt``), the predicted flow (``flow_pred``, and
``flow_gt``) and a ``summary`` strip of all of them in that order, each panel titled, with the keys beside
them (:mod:`evdepth.panels`: event colours, a depth colour bar in metres, the flow wheel in px/bin). Paired
images share one colour scale (events with IWEs, predicted with GT depth, predicted with GT flow) so they can
be compared by eye.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evdepth.panels import Keys, Panel, labelled_grid
from evdepth.viz import depth_rgb, events_rgb, flow_rgb

# Percentile of the positive values used as full scale of a shared colour map (robust to hot pixels).
_SCALE_PERCENTILE = 99.0
# Depth percentile shown at full brightness.
_NEAR_PERCENTILE = 1.0
# Full scale of a colour map over values that are all zero or invalid (what evdepth.viz falls back to).
_EMPTY_SCALE = 1.0


def _percentile_of_positive(values: list[np.ndarray], q: float) -> float | None:
    pos = [v[np.isfinite(v) & (v > 0)] for v in values]
    pos = [v for v in pos if v.size]
    return float(np.percentile(np.concatenate(pos), q)) if pos else None


@dataclass
class WindowPictures:
    """Arrays of one window (numpy, CPU). Shapes: H x W sensor.

    - ``events`` (2, H, W): count frames of the window's bins, summed (negative, positive);
    - ``iwe_pred`` (2, H, W): IWE with the predicted flow at the chosen reference; ``iwe_gt`` with GT flow;
    - ``depth_pred`` (H, W): predicted depth, median-scaled to the GT when there is one [m];
      ``depth_gt`` (H, W) [m, 0 = invalid];
    - ``flow_pred`` (2, H, W), ``flow_gt`` (2, H, W): flow of one bin [px/bin].
    """

    events: np.ndarray
    iwe_pred: np.ndarray
    depth_pred: np.ndarray
    flow_pred: np.ndarray
    iwe_gt: np.ndarray | None = None
    depth_gt: np.ndarray | None = None
    flow_gt: np.ndarray | None = None

    def render(self) -> dict[str, np.ndarray]:
        """Name -> (H, W, 3) uint8 RGB image; ``summary`` is the row of every other image."""
        iwes = [a for a in (self.events, self.iwe_pred, self.iwe_gt) if a is not None]
        max_count = _percentile_of_positive(iwes, _SCALE_PERCENTILE)
        depths = [a for a in (self.depth_pred, self.depth_gt) if a is not None]
        near = _percentile_of_positive(depths, _NEAR_PERCENTILE)
        flows = [np.hypot(*a) for a in (self.flow_pred, self.flow_gt) if a is not None]
        max_flow = _percentile_of_positive(flows, _SCALE_PERCENTILE)

        out = {
            "events": events_rgb(self.events, max_count=max_count),
            "iwe_pred": events_rgb(self.iwe_pred, max_count=max_count),
        }
        if self.iwe_gt is not None:
            out["iwe_gt"] = events_rgb(self.iwe_gt, max_count=max_count)
        out["depth_pred"] = depth_rgb(self.depth_pred, min_depth=near)
        if self.depth_gt is not None:
            out["depth_gt"] = depth_rgb(self.depth_gt, min_depth=near)
        out["flow_pred"] = flow_rgb(self.flow_pred, max_flow=max_flow)
        if self.flow_gt is not None:
            out["flow_gt"] = flow_rgb(self.flow_gt, max_flow=max_flow)
        panels, keys = self.summary_panels(out, near, max_flow)
        out["summary"] = labelled_grid([panels], keys)
        return out

    def summary_panels(
        self, images: dict[str, np.ndarray], near: float | None, max_flow: float | None
    ) -> tuple[list[Panel], Keys]:
        """The titled panels of the ``summary`` strip (``images``: name -> RGB, in strip order) and its keys
        at the scales the images were drawn with (``near`` [m], ``max_flow`` [px/bin]; None: every value was
        0 or invalid, drawn at evdepth.viz's fallback scale)."""
        scaled = " (median-scaled)" if self.depth_gt is not None else ""
        titles = {
            "events": "events of the window",
            "iwe_pred": "IWE, predicted flow",
            "iwe_gt": "IWE, GT flow",
            "depth_pred": f"predicted depth{scaled}",
            "depth_gt": "GT depth (black: none)",
            "flow_pred": "predicted flow (1 bin)",
            "flow_gt": "GT flow (1 bin)",
        }
        keys = Keys(
            events=True,
            min_depth=_EMPTY_SCALE if near is None else near,
            max_flow=_EMPTY_SCALE if max_flow is None else max_flow,
        )
        return [Panel(titles[name], image) for name, image in images.items()], keys
