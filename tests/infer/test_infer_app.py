"""The ``evdepth-infer`` app end to end: videos read back, PNGs against an independent run, the data sources,
MLflow, Rerun, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from infer_helpers import N_BINS, lightning_checkpoint

from evdepth.apps.infer import run
from evdepth.components import build_net
from evdepth.data.format import SequenceFile
from evdepth.errors import EvdepthInputError
from evdepth.events.frames import count_frame
from evdepth.infer.frame_canvas import CAPTION_HEIGHT, GAP, TITLE_HEIGHT, frame_size
from evdepth.model import DepthPoseNet
from evdepth.viz import depth_rgb, events_rgb

REAL_AEDAT4 = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "dvxplorer_sample.aedat4"
# Plain-PyTorch backend (no compiler), 5-bin windows (the last of 12 bins: 2), PNGs of bins 3, 7, 11, scale 1.
FAST = ["backend=batched", "device=cpu", "progress=false", "loss.window=5", "png_every=4", "render.scale=1"]


def _cfg(overrides: list[str]):
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return compose(config_name="infer", overrides=overrides)


def read_video(path: Path) -> list[np.ndarray]:
    """Every frame of an MP4 (RGB), decoded with OpenCV."""
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened(), path
    frames = []
    while True:
        ok, bgr = capture.read()
        if not ok:
            break
        frames.append(bgr[..., ::-1])
    capture.release()
    return frames


def panel(image: np.ndarray, k: int, height: int, width: int) -> np.ndarray:
    """Panel k (0 events, 1 IWE, 2 inverse depth) of a frame at scale 1."""
    y, x = CAPTION_HEIGHT + TITLE_HEIGHT, k * (width + GAP)
    return image[y : y + height, x : x + width]


def test_video_and_pngs_on_a_recording_without_gt(tmp_path, recordings, infer_ckpt):
    doc = run(_cfg([f"ckpt={infer_ckpt}", f"data_path={recordings / 'recording.h5'}", *FAST]), tmp_path)
    [seq] = doc["sequences"]
    assert seq["n_bins"] == N_BINS and doc["n_bins"] == N_BINS and doc["bins_per_s"] > 0
    assert seq["fps"] == pytest.approx(50.0) and doc["run_id"] is None and not doc["logged_to_run"]
    assert json.loads((tmp_path / "infer.json").read_text())["sequences"][0]["video"] == seq["video"]
    frames = read_video(Path(seq["video"]))
    h, w = frame_size(40, 48, 1)
    assert len(frames) == N_BINS and all(f.shape == (h, w, 3) for f in frames)
    capture = cv2.VideoCapture(seq["video"])
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(50.0)
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == N_BINS
    capture.release()
    pngs = sorted((tmp_path / "frames" / "recording").iterdir())
    assert [p.name for p in pngs] == ["bin_000003.png", "bin_000007.png", "bin_000011.png"]
    assert seq["pngs"] == [str(p) for p in pngs]
    assert not list(tmp_path.rglob("*.tmp*"))  # nothing half-written left

    # Independently: the network bin by bin from a zero state on count frames of the file's events.
    net = build_net(_cfg([]).model)  # the app's network config (min_depth)
    net.load_state_dict({k[4:]: v for k, v in torch.load(infer_ckpt)["state_dict"].items()})
    net.eval()
    with SequenceFile(recordings / "recording.h5") as sf, torch.no_grad():
        events = sf.read_bins(0, N_BINS)
        counts = [count_frame(ev.x, ev.y, ev.p, 40, 48) for ev in events]
        depths = [net(torch.from_numpy(c[None]).float())[0][0, 0].numpy() for c in counts]
    inv_max = seq["inv_depth_max"]
    for png in pngs:
        b = int(png.stem.split("_")[1])
        image = cv2.imread(str(png))[..., ::-1]
        assert image.shape == (h, w, 3)
        np.testing.assert_array_equal(panel(image, 0, 40, 48), events_rgb(counts[b]))
        expected_depth = depth_rgb(depths[b].astype(np.float64), min_depth=1.0 / inv_max)
        assert np.abs(panel(image, 2, 40, 48).astype(int) - expected_depth).max() <= 1
        iwe = panel(image, 1, 40, 48)
        assert (iwe != 255).any() and not np.array_equal(iwe, panel(image, 0, 40, 48))
        # The caption (the time stamp) and the titles are drawn: dark pixels in those strips.
        assert (image[:CAPTION_HEIGHT] < 128).any() and (
            image[CAPTION_HEIGHT : CAPTION_HEIGHT + TITLE_HEIGHT] < 128
        ).any()
    # The PNG is the video's frame (up to the codec's loss).
    assert np.abs(frames[7].astype(int) - cv2.imread(str(pngs[1]))[..., ::-1]).mean() < 8


def test_a_folder_with_and_without_gt_and_the_default_window(tmp_path, recordings, infer_ckpt):
    overrides = [f"ckpt={infer_ckpt}", f"data_path={recordings}", "max_bins=7", "png_every=null", *FAST[:3]]
    doc = run(_cfg(overrides + ["render.scale=2"]), tmp_path)
    assert [s["name"] for s in doc["sequences"]] == ["recording", "with_gt"]
    for seq in doc["sequences"]:
        frames = read_video(Path(seq["video"]))
        assert len(frames) == 7 and frames[0].shape == (*frame_size(40, 48, 2), 3) and seq["pngs"] == []
    assert not (tmp_path / "frames").exists()


def test_bad_input_is_one_clear_error(tmp_path, recordings, infer_ckpt):
    data = f"data_path={recordings}"
    with pytest.raises(EvdepthInputError, match=r"ckpt.*nope.ckpt.*does not exist"):
        run(_cfg([f"ckpt={tmp_path / 'nope.ckpt'}", data, *FAST]), tmp_path)
    with pytest.raises(EvdepthInputError, match="exactly one of ckpt"):
        run(_cfg([data, *FAST]), tmp_path)
    bare = tmp_path / "net.pt"
    torch.save(DepthPoseNet().state_dict(), bare)
    with pytest.raises(EvdepthInputError, match=r"dataset=<name>.*data_path=.*found neither"):
        run(_cfg([f"ckpt={bare}", *FAST]), tmp_path)
    with pytest.raises(EvdepthInputError, match=r"png_every.*>= 1.*0"):
        run(_cfg([f"ckpt={bare}", data, *FAST, "png_every=0"]), tmp_path)
    with pytest.raises(EvdepthInputError, match=r"render.scale.*>= 1"):
        run(_cfg([f"ckpt={bare}", data, *FAST, "render.scale=0"]), tmp_path)
    with pytest.raises(EvdepthInputError, match=r"data_path.*does not exist"):
        run(_cfg([f"ckpt={bare}", f"data_path={tmp_path / 'none'}", *FAST]), tmp_path)
    small = lightning_checkpoint(DepthPoseNet(hidden_channels=32), tmp_path / "small.ckpt")
    with pytest.raises(EvdepthInputError, match=r"memory\..*\(192, 64, 3, 3\).*\(96, 64, 3, 3\)"):
        run(_cfg([f"ckpt={small}", data, *FAST]), tmp_path)
    assert not (tmp_path / "videos").exists()


def test_live_without_the_rerun_sdk_is_a_clear_error(tmp_path, recordings, infer_ckpt, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    with pytest.raises(EvdepthInputError, match=r"live.*rerun-sdk.*not installed"):
        run(_cfg([f"ckpt={infer_ckpt}", f"data_path={recordings}", "+live=true", *FAST]), tmp_path)
    assert not (tmp_path / "videos").exists()


def test_live_streams_to_a_rerun_recording(tmp_path, recordings, infer_ckpt):
    pytest.importorskip("rerun", reason="the optional extra evdepth[live] (rerun-sdk) is not installed")
    rrd = tmp_path / "live.rrd"
    overrides = [f"ckpt={infer_ckpt}", f"data_path={recordings / 'recording.h5'}", "+live=true"]
    run(_cfg([*overrides, f"rerun.save={rrd}", *FAST]), tmp_path)
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(rrd).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    panels = ("events", "iwe", "inverse_depth", "frame")
    assert {f"/recording/{p}": N_BINS for p in panels}.items() <= rows.items()  # every panel of every bin


@pytest.mark.slow  # the simulator generates a (tiny) synthetic test split
def test_the_synthetic_dataset_through_the_cache(tmp_path, infer_ckpt):
    overrides = [
        f"ckpt={infer_ckpt}",
        "dataset=synthetic",
        f"cache_root={tmp_path / 'cache'}",
        "num_workers=0",
        "dataset.height=40",
        "dataset.width=48",
        "dataset.sequence_duration=0.2",
        "dataset.splits.train=0",
        "dataset.splits.val=0",
        "dataset.splits.test=1",
        *FAST,
    ]
    doc = run(_cfg(overrides), tmp_path / "run")
    [seq] = doc["sequences"]
    assert "(test)" in doc["data"] and seq["n_bins"] == 10 and seq["fps"] == pytest.approx(50.0)
    assert len(read_video(Path(seq["video"]))) == 10


@pytest.mark.slow  # converts the real recording
def test_the_real_dvxplorer_recording(tmp_path, infer_ckpt):
    if not REAL_AEDAT4.is_file():
        pytest.skip(f"the real DVXplorer recording is absent ({REAL_AEDAT4}); see shared/data/README.md")
    overrides = [
        f"ckpt={infer_ckpt}",
        "dataset=aedat4",
        f"dataset.path={REAL_AEDAT4}",
        "dataset.subsample=2",  # 320 x 240 -> 160 x 120, the paper's drone size
        f"cache_root={tmp_path / 'cache'}",
        "max_bins=20",
        *FAST,
    ]
    doc = run(_cfg(overrides), tmp_path / "run")
    [seq] = doc["sequences"]
    assert "(train)" in doc["data"] and seq["n_bins"] == 20 and seq["fps"] == pytest.approx(100.0)
    frames = read_video(Path(seq["video"]))
    assert len(frames) == 20 and frames[0].shape == (*frame_size(120, 160, 1), 3)
    assert len(seq["pngs"]) == 5


@pytest.mark.slow  # an MLflow store
def test_the_outputs_are_logged_into_the_checkpoints_run(tmp_path, recordings, infer_ckpt, monkeypatch):
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    (tmp_path / "mlruns").mkdir()
    client = MlflowClient(uri)
    exp = client.create_experiment(
        "infer-test", artifact_location=(tmp_path / "mlruns" / "artifacts").as_uri()
    )
    run_id = client.create_run(exp).info.run_id
    client.log_artifact(run_id, str(infer_ckpt), "checkpoints")
    data = f"data_path={recordings / 'recording.h5'}"
    doc = run(_cfg([f"run_id={run_id}", data, *FAST]), tmp_path / "by_id")
    assert doc["run_id"] == run_id and doc["logged_to_run"] and doc["global_step"] == 42
    logged = {a.path for a in client.list_artifacts(run_id, "infer")}
    assert {"infer/infer.json", "infer/videos", "infer/frames"} <= logged
    assert [a.path for a in client.list_artifacts(run_id, "infer/videos")] == ["infer/videos/recording.mp4"]
    assert not run(_cfg([f"run_id={run_id}", data, "log_to_run=false", *FAST]), tmp_path / "off")[
        "logged_to_run"
    ]


@pytest.mark.slow  # fresh interpreters importing torch and hydra
def test_the_command_line(tmp_path, recordings, infer_ckpt):
    exe = Path(sys.executable).with_name("evdepth-infer")
    command = (
        [str(exe)] if exe.is_file() else [sys.executable, "-c", "from evdepth.apps.infer import main; main()"]
    )
    out = subprocess.run([*command, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ckpt" in out.stdout and "png_every" in out.stdout and "live" in out.stdout
    bad = [f"ckpt={infer_ckpt}", f"data_path={recordings}", "png_every=0", f"hydra.run.dir={tmp_path}"]
    out = subprocess.run([*command, *bad], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "evdepth-infer: error: infer: field 'png_every': expected an integer >= 1 or null, found 0"
    ]
