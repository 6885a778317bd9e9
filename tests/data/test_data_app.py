"""Colour maps (evdepth.viz) and the ``evdepth-data`` app (generation + preview)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest

from evdepth.viz import depth_rgb, events_rgb, flow_rgb, grid, save_png


def test_flow_colour_wheel_directions():
    # u, v of 5 pixels: zero, +x, -x, +y (down), half of +x.
    flow = np.array([[[0.0, 1.0, -1.0, 0.0, 0.5]], [[0.0, 0.0, 0.0, 1.0, 0.0]]])
    rgb = flow_rgb(flow, max_flow=1.0)[0]
    np.testing.assert_array_equal(rgb[0], [255, 255, 255])  # no motion: white
    np.testing.assert_array_equal(rgb[1], [255, 0, 0])  # right: red (start of the Middlebury wheel)
    np.testing.assert_array_equal(rgb[2], [0, 209, 255])  # left: wheel entry 27 = (0, 1 - 2/11, 1)
    np.testing.assert_array_equal(rgb[3], [255, 230, 0])  # down: between entries 13 and 14 (R-Y)
    np.testing.assert_array_equal(rgb[4], [255, 128, 128])  # half magnitude: half saturation
    bad = flow.copy()
    bad[0, 0, 1] = np.nan
    np.testing.assert_array_equal(flow_rgb(bad, max_flow=1.0)[0, 1], [0, 0, 0])


def test_depth_and_event_colours():
    rgb = depth_rgb(np.array([[1.0, 2.0, 4.0, 0.0]]), min_depth=1.0)[0].astype(int)
    brightness = rgb.sum(axis=1)
    assert brightness[0] > brightness[1] > brightness[2] > 0 and brightness[3] == 0  # near is bright
    frame = np.zeros((2, 1, 3))
    frame[1, 0, 0] = 4  # positive only
    frame[0, 0, 1] = 4  # negative only
    rgb = events_rgb(frame, max_count=4)[0]
    np.testing.assert_array_equal(rgb, [[255, 0, 0], [0, 0, 255], [255, 255, 255]])


def test_png_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    tiles = grid([[img, img], [img]], pad=1)
    assert tiles.shape == (11, 15, 3)
    path = save_png(tmp_path / "a.png", tiles, scale=2)
    back = cv2.imread(str(path))[..., ::-1]
    np.testing.assert_array_equal(back[::2, ::2], tiles)
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]


TINY = [
    "dataset.height=32",
    "dataset.width=40",
    "dataset.sequence_duration=0.1",
    "dataset.bin_duration=0.01",
    "dataset.splits.train=2",
    "dataset.splits.val=0",
    "dataset.splits.test=0",
    "num_workers=0",
    "progress=false",
    "preview.bins=2",
    "preview.sequences=1",
    "preview.scale=1",
]


def test_app_generates_and_previews(tmp_path):
    from hydra import compose, initialize_config_module

    from evdepth.apps.data import preview_panels, run
    from evdepth.data.format import SequenceFile
    from evdepth.events.frames import count_frame

    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=[*TINY, f"cache_root={tmp_path / 'cache'}"])
    cached, written = run(cfg, tmp_path / "run")
    assert cached.generated == 2 and len(cached.files["train"]) == 2
    names = sorted(p.name for p in written)
    assert names == sorted(
        ["train_seq0000.png"]
        + [f"train_seq0000_bin{j:04d}_{k}.png" for j in (0, 9) for k in ("events", "depth", "flow")]
    )
    with SequenceFile(cached.files["train"][0]) as f:
        ev = f.read_bins(9, 10)[0]
    events_png = cv2.imread(str(tmp_path / "run/preview/train_seq0000_bin0009_events.png"))
    assert events_png.shape == (32, 40, 3)
    has_events = count_frame(ev.x, ev.y, ev.p, 32, 40).sum(axis=0) > 0
    np.testing.assert_array_equal(np.any(events_png != 255, axis=2), has_events)  # white = no events
    grid_png = cv2.imread(str(tmp_path / "run/preview/train_seq0000.png"))
    assert grid_png.shape[0] > 2 * 32 and grid_png.shape[1] > 3 * 40  # the labelled grid: titles, keys
    # rows = bins, columns = events / depth / flow, each titled; keys at the scales the panels were drawn
    with SequenceFile(cached.files["train"][0]) as f:
        chosen, rows, keys = preview_panels(f, 2, cfg.dataset.min_events_per_bin)
    assert chosen == [0, 9]
    assert [[p.title for p in row] for row in rows] == [
        [f"events of bin {j}", f"GT depth at edge {j + 1}", f"GT flow of bin {j}"] for j in chosen
    ]
    assert keys.events and keys.min_depth > 0 and keys.max_flow > 0
    np.testing.assert_array_equal(rows[1][0].image, events_png[..., ::-1])

    cached_again, _ = run(cfg, tmp_path / "run2")
    assert cached_again.generated == 0


@pytest.mark.slow
def test_console_script(tmp_path):
    exe = shutil.which("evdepth-data") or os.path.join(os.path.dirname(sys.executable), "evdepth-data")
    help_run = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert help_run.returncode == 0 and "dataset" in help_run.stdout, help_run.stderr
    env = {**os.environ, "EVDEPTH_DATA_DIR": str(tmp_path / "cache")}
    done = subprocess.run(
        [exe, *TINY, f"hydra.run.dir={tmp_path / 'run'}"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert str(tmp_path / "cache") in done.stdout and "preview" in done.stdout
    assert (tmp_path / "run/preview/train_seq0000.png").is_file()
    bad = subprocess.run(
        [exe, "dataset.bin_duration=-1", f"hydra.run.dir={tmp_path / 'bad'}"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=tmp_path,
    )
    assert bad.returncode != 0 and "dataset.bin_duration" in bad.stderr


@pytest.mark.parametrize(
    ("dataset", "key"), [("mvsec", "dataset.root"), ("dsec", "dataset.root"), ("aedat4", "dataset.path")]
)
def test_a_required_key_left_out_is_one_line_naming_the_override(dataset, key, tmp_path, capsys):
    from hydra import compose, initialize_config_module

    from evdepth.apps.cli import INPUT_ERROR_STATUS, cli_errors
    from evdepth.apps.data import run

    with initialize_config_module("evdepth.conf", version_base="1.3"):
        cfg = compose("data", overrides=[f"dataset={dataset}", f"cache_root={tmp_path}"])
    with pytest.raises(SystemExit) as stop, cli_errors("evdepth-data"):  # what evdepth-data's main does
        run(cfg, tmp_path / "run")
    assert stop.value.code == INPUT_ERROR_STATUS
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line == f"evdepth-data: error: {key}: a value is required (add {key}=<value> to the command)"
