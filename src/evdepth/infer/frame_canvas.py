"""One frame of the inference video: titled panels side by side under a caption, as RGB uint8 (h, w, 3).

Panels, left to right (each enlarged ``scale`` x, nearest pixel, under a title strip):

- ``events``: the count frame of the bin (the network's input), :func:`~evdepth.viz.events_rgb` (positive
  events red, negative blue, on white);
- ``IWE``: the image of the window's events warped with the predicted flow to the bin's end edge
  (:func:`~evdepth.viz.events_rgb`, its own robust full scale): sharp edges where the flow is right;
- ``inverse depth``: :func:`~evdepth.viz.depth_rgb` with one fixed full scale (``inv_depth_max``, the same
  for every frame of a video, so colours compare across frames) and a colour bar labelled in inverse depth
  [1 / the network's depth unit] at its top, middle and bottom.

The caption strip on top names the sequence, the time of the bin's end edge [s, the file's clock] and the
bin. Frame sizes are even (MP4 encoders want that): a white column / row pads them where needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from evdepth.checks import check_int, check_positive
from evdepth.errors import input_error
from evdepth.viz import depth_rgb, events_rgb

# Layout [px] and text (OpenCV's Hershey fonts; sizes are font-scale multiples of ~22 px).
TITLE_HEIGHT = 18
CAPTION_HEIGHT = 22
GAP = 4
BAR_GAP = 2
BAR_WIDTH = 14
BAR_LABEL_WIDTH = 52
TEXT_MARGIN = 4
FONT = cv2.FONT_HERSHEY_SIMPLEX
TITLE_FONT_SCALE = 0.45
CAPTION_FONT_SCALE = 0.5
TEXT_COLOUR = (0, 0, 0)
BACKGROUND = 255
#: The panels' names (:func:`panel_images`) and titles, left to right.
PANELS = ("events", "iwe", "inverse_depth")
TITLES = ("events", "IWE (predicted flow)", "inverse depth")


@dataclass
class FramePanels:
    """The arrays of one bin's frame (numpy, CPU; H x W sensor).

    - ``events`` (2, H, W): the bin's count frame (negative, positive);
    - ``iwe`` (2, H, W): the window's events warped to the bin's end edge;
    - ``depth`` (H, W): the predicted depth at that edge (the network's unit, > 0).
    """

    events: np.ndarray
    iwe: np.ndarray
    depth: np.ndarray


def _text(img: np.ndarray, text: str, height: int, font_scale: float) -> None:
    """Write ``text`` into the strip ``img`` (height px, white), left-aligned, vertically centred."""
    (_, text_h), _ = cv2.getTextSize(text, FONT, font_scale, 1)
    baseline_y = (height + text_h) // 2
    cv2.putText(img, text, (TEXT_MARGIN, baseline_y), FONT, font_scale, TEXT_COLOUR, 1, cv2.LINE_AA)


def _strip(width: int, height: int) -> np.ndarray:
    return np.full((height, width, 3), BACKGROUND, dtype=np.uint8)


def colour_bar(height: int, inv_depth_max: float) -> np.ndarray:
    """(height, BAR_WIDTH + BAR_LABEL_WIDTH, 3) the inverse-depth colour bar of :func:`depth_rgb` with full
    scale ``inv_depth_max`` (top) down to 0 (bottom), labelled at the top, middle and bottom.

    The colours come from :func:`~evdepth.viz.depth_rgb` itself (a column of depths whose inverse runs
    through the scale at the centres of the rows), so the bar is the panel's map by construction.
    """
    fraction = (height - np.arange(height) - 0.5) / height  # inverse depth / full scale, top to bottom
    depth = (1.0 / (fraction * inv_depth_max))[:, None].repeat(BAR_WIDTH, axis=1)
    bar = depth_rgb(depth, min_depth=1.0 / inv_depth_max)
    labels = _strip(BAR_LABEL_WIDTH, height)
    for value, y in ((inv_depth_max, 0), (inv_depth_max / 2, height // 2), (0.0, height - 1)):
        (_, text_h), _ = cv2.getTextSize("0", FONT, TITLE_FONT_SCALE, 1)
        baseline_y = int(np.clip(y + text_h // 2, text_h, height - 1))
        cv2.line(labels, (0, y), (TEXT_MARGIN - 1, y), TEXT_COLOUR, 1)
        cv2.putText(
            labels, f"{value:.3g}", (TEXT_MARGIN + 1, baseline_y), FONT, TITLE_FONT_SCALE, TEXT_COLOUR, 1
        )
    return np.concatenate([bar, labels], axis=1)


def panel_images(panels: FramePanels, inv_depth_max: float) -> dict[str, np.ndarray]:
    """The three panels, unscaled and untitled: ``events``, ``iwe``, ``inverse_depth`` -> (H, W, 3) uint8 RGB.

    Args:
        panels: the bin's arrays.
        inv_depth_max: inverse depth shown at full brightness (> 0), fixed for a video.
    """
    inv_depth_max = check_positive("panel_images", "inv_depth_max", inv_depth_max)
    H, W = panels.depth.shape
    for name in ("events", "iwe"):
        if getattr(panels, name).shape != (2, H, W):
            raise input_error("panel_images", name, f"shape {(2, H, W)}", getattr(panels, name).shape)
    return {
        "events": events_rgb(panels.events),
        "iwe": events_rgb(panels.iwe),
        "inverse_depth": depth_rgb(panels.depth, min_depth=1.0 / inv_depth_max),
    }


class FrameCanvas:
    """The frames of one video: H x W panels enlarged ``scale`` x, the inverse-depth full scale
    ``inv_depth_max`` (> 0) of its colour bar. The static parts (titles, colour bar, background) are drawn
    once; :meth:`frame` pastes a bin's panels and caption into a copy.
    """

    def __init__(self, height: int, width: int, scale: int, inv_depth_max: float) -> None:
        self.height = check_int("FrameCanvas", "height", height, low=1)
        self.width = check_int("FrameCanvas", "width", width, low=1)
        self.scale = check_int("FrameCanvas", "render.scale", scale, low=1)
        self.inv_depth_max = check_positive("FrameCanvas", "inv_depth_max", inv_depth_max)
        h, w = height * scale, width * scale
        self.size = frame_size(height, width, scale)
        template = np.full((*self.size, 3), BACKGROUND, dtype=np.uint8)
        self._panel_y = CAPTION_HEIGHT + TITLE_HEIGHT
        self._panel_x = [k * (w + GAP) for k in range(len(PANELS))]
        for x, title in zip(self._panel_x, TITLES, strict=True):
            _text(template[CAPTION_HEIGHT : self._panel_y, x : x + w], title, TITLE_HEIGHT, TITLE_FONT_SCALE)
        bar_x = self._panel_x[-1] + w + BAR_GAP
        bar = colour_bar(h, self.inv_depth_max)
        template[self._panel_y : self._panel_y + h, bar_x : bar_x + bar.shape[1]] = bar
        self._template = template

    def frame(self, images: dict[str, np.ndarray], caption: str) -> np.ndarray:
        """The frame (module docstring) of one bin's :func:`panel_images` and caption: (h, w, 3) uint8 RGB,
        h and w even (:attr:`size`)."""
        out = self._template.copy()
        s, h, w = self.scale, self.height * self.scale, self.width * self.scale
        for x, name in zip(self._panel_x, PANELS, strict=True):
            img = images[name]
            if img.shape != (self.height, self.width, 3):
                raise input_error("FrameCanvas", name, f"shape {(self.height, self.width, 3)}", img.shape)
            if s != 1:
                img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST)
            out[self._panel_y : self._panel_y + h, x : x + w] = img
        _text(out[:CAPTION_HEIGHT], caption, CAPTION_HEIGHT, CAPTION_FONT_SCALE)
        return out


def frame_size(height: int, width: int, scale: int) -> tuple[int, int]:
    """(h, w) of the frames of :class:`FrameCanvas` for an H x W sensor and ``scale`` (both even)."""
    h = CAPTION_HEIGHT + TITLE_HEIGHT + height * scale
    w = 3 * width * scale + 2 * GAP + BAR_GAP + BAR_WIDTH + BAR_LABEL_WIDTH
    return h + h % 2, w + w % 2
