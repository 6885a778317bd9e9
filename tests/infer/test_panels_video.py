"""The inference frame (panels, titles, colour bar, caption) and the atomic MP4 writer."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.infer.frame_canvas import (
    BAR_GAP,
    BAR_WIDTH,
    CAPTION_HEIGHT,
    GAP,
    PANELS,
    TITLE_HEIGHT,
    FrameCanvas,
    FramePanels,
    colour_bar,
    frame_size,
    panel_images,
)
from evdepth.infer.video import Mp4Writer
from evdepth.viz import depth_rgb, events_rgb


def _panels(height: int, width: int, seed: int = 0) -> FramePanels:
    rng = np.random.default_rng(seed)
    return FramePanels(
        events=rng.poisson(0.5, (2, height, width)).astype(np.float32),
        iwe=rng.poisson(3.0, (2, height, width)).astype(np.float32),
        depth=rng.uniform(1.0, 8.0, (height, width)),
    )


@pytest.mark.parametrize(("height", "width", "scale"), [(40, 48, 1), (45, 61, 2), (120, 160, 3)])
def test_the_frame_holds_the_panels_enlarged_at_their_places(height, width, scale):
    arrays = _panels(height, width)
    canvas = FrameCanvas(height, width, scale, inv_depth_max=0.8)
    images = panel_images(arrays, canvas.inv_depth_max)
    frame = canvas.frame(images, "seq   t = 1.234 s   bin 7")
    assert frame.shape == (*frame_size(height, width, scale), 3) == (*canvas.size, 3)
    assert frame.shape[0] % 2 == 0 and frame.shape[1] % 2 == 0 and frame.dtype == np.uint8
    expected = {
        "events": events_rgb(arrays.events),
        "iwe": events_rgb(arrays.iwe),
        "inverse_depth": depth_rgb(arrays.depth, min_depth=1 / 0.8),
    }
    y = CAPTION_HEIGHT + TITLE_HEIGHT
    h, w = height * scale, width * scale
    for k, name in enumerate(PANELS):
        x = k * (w + GAP)
        big = np.repeat(np.repeat(expected[name], scale, axis=0), scale, axis=1)
        np.testing.assert_array_equal(frame[y : y + h, x : x + w], big)
        assert (frame[CAPTION_HEIGHT:y, x : x + w] < 128).any()  # its title
    assert (frame[:CAPTION_HEIGHT] < 128).any()  # the caption
    # A second frame reuses the template: no caption of the first is left over.
    other = canvas.frame(images, "seq")
    assert (other[:CAPTION_HEIGHT] != frame[:CAPTION_HEIGHT]).any()
    np.testing.assert_array_equal(other[CAPTION_HEIGHT:], frame[CAPTION_HEIGHT:])


def test_the_colour_bar_is_the_depth_panels_map():
    inv_max, height = 2.5, 100
    bar = colour_bar(height, inv_max)[:, :BAR_WIDTH]
    # Row r holds inverse depth inv_max (height - r - 0.5) / height: the top is the panel's full brightness.
    top = depth_rgb(np.full((1, 1), 1 / (inv_max * (height - 0.5) / height)), min_depth=1 / inv_max)
    np.testing.assert_array_equal(bar[0, 0], top[0, 0])
    full = depth_rgb(np.full((1, 1), 1 / inv_max), min_depth=1 / inv_max)[0, 0]
    far = depth_rgb(np.full((1, 1), 1e9), min_depth=1 / inv_max)[0, 0]
    assert np.abs(bar[0, 0].astype(int) - full).max() <= 3 and np.abs(bar[-1, 0].astype(int) - far).max() <= 3
    assert (np.diff(bar[:, 0].astype(int).sum(axis=1)) <= 0).all()  # magma darkens monotonically downwards
    canvas = FrameCanvas(40, 48, 1, inv_max)
    frame = canvas.frame(panel_images(_panels(40, 48), inv_max), "")
    x = 3 * 48 + 2 * GAP + BAR_GAP
    y = CAPTION_HEIGHT + TITLE_HEIGHT
    np.testing.assert_array_equal(
        frame[y : y + 40, x : x + BAR_WIDTH], colour_bar(40, inv_max)[:, :BAR_WIDTH]
    )
    labels = frame[y : y + 40, x + BAR_WIDTH :]
    assert (labels < 128).any()  # the tick labels


def test_bad_panels_are_refused():
    arrays = _panels(40, 48)
    with pytest.raises(EvdepthInputError, match=r"iwe.*\(2, 40, 48\)"):
        panel_images(FramePanels(arrays.events, arrays.iwe[:, :20], arrays.depth), 1.0)
    with pytest.raises(EvdepthInputError, match="inv_depth_max"):
        panel_images(arrays, 0.0)
    with pytest.raises(EvdepthInputError, match=r"render.scale.*>= 1"):
        FrameCanvas(40, 48, 0, 1.0)
    canvas = FrameCanvas(40, 48, 1, 1.0)
    images = panel_images(_panels(40, 50), 1.0)
    with pytest.raises(EvdepthInputError, match=r"events.*\(40, 48, 3\)"):
        canvas.frame(images, "")


def test_the_video_is_written_atomically_and_reads_back(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (64, 96, 3), dtype=np.uint8) for _ in range(5)]
    path = tmp_path / "out" / "v.mp4"
    with Mp4Writer(path, fps=25.0) as video:
        for f in frames:
            video.write(f)
        assert not path.exists()  # only a temporary file until the end
    capture = cv2.VideoCapture(str(path))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 5 and capture.get(cv2.CAP_PROP_FPS) == 25.0
    ok, first = capture.read()
    assert ok and first.shape == (64, 96, 3)
    capture.release()
    assert sorted(p.name for p in path.parent.iterdir()) == ["v.mp4"]

    with pytest.raises(EvdepthInputError, match=r"size of the first frame"):
        with Mp4Writer(tmp_path / "bad.mp4", fps=25.0) as video:
            video.write(frames[0])
            video.write(frames[0][:32])
    with pytest.raises(KeyboardInterrupt):
        with Mp4Writer(tmp_path / "stopped.mp4", fps=25.0) as video:
            video.write(frames[0])
            raise KeyboardInterrupt
    with pytest.raises(EvdepthInputError, match="at least one frame"):
        with Mp4Writer(tmp_path / "empty.mp4", fps=25.0):
            pass
    with pytest.raises(EvdepthInputError, match="even width and height"):
        with Mp4Writer(tmp_path / "odd.mp4", fps=25.0) as video:
            video.write(frames[0][:63])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing left of the failed ones
    with pytest.raises(EvdepthInputError, match="four-character"):
        Mp4Writer(tmp_path / "x.mp4", fps=25.0, codec="h264x")
    with pytest.raises(EvdepthInputError, match="fps"):
        Mp4Writer(tmp_path / "x.mp4", fps=0)
