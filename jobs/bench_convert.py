"""Conversion throughput of the MVSEC reader + converter (events/s, peak memory), on a synthetic recording.

Writes a synthetic recording in MVSEC's exact layout at the real DAVIS346 resolution (260 x 346) into a
temporary folder: ``--events`` uniformly random events at ``--rate`` events/s (MVSEC outdoor_day2: about
150 M events over 650 s, ~230 k/s), GT depth frames at 20 Hz and poses at 100 Hz, an equidistant
calibration like MVSEC's and the dataset's ``_x_map`` / ``_y_map`` files. Then converts it with the
``dataset=mvsec`` config (``conf/dataset/mvsec.yaml``: crop, 10 ms bins, chunk size) in a child process,
so that the child's peak resident memory is the conversion's alone.

Usage::

    python jobs/bench_convert.py                          # 3 M events
    python jobs/bench_convert.py --events 10000000 --out outputs/bench_convert.csv

Writes a CSV (``--out``, default ``outputs/bench_convert.csv``): metric, value, unit, details.
"""

from __future__ import annotations

import argparse
import multiprocessing
import resource
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import yaml

CSV_COLUMNS = ("metric", "value", "unit", "details")
RAW_H, RAW_W = 260, 346
# An MVSEC-like left DAVIS calibration (equidistant) and rectified projection.
INTRINSICS = [226.4, 226.1, 173.6, 133.7]
COEFFS = [-0.048, 0.008, -0.012, 0.004]
PROJECTION = [[199.7, 0.0, 177.4, 0.0], [0.0, 199.7, 126.8, 0.0], [0.0, 0.0, 1.0, 0.0]]
DEPTH_HZ, POSE_HZ = 20.0, 100.0
WRITE_CHUNK = 1 << 20
# The full MVSEC outdoor_day2 recording, for the projected conversion time.
OUTDOOR_DAY2_EVENTS = 150e6


def write_recording(root: Path, n_events: int, rate: float, seed: int) -> str:
    """An MVSEC-layout recording ``outdoor_day1`` under ``root/outdoor_day``; returns the sequence name."""
    from evdepth.geometry.distortion import DistortedCamera, undistort_points

    folder = root / "outdoor_day"
    calib = folder / "outdoor_day_calib"
    calib.mkdir(parents=True)
    cam = {
        "camera_model": "pinhole",
        "distortion_model": "equidistant",
        "distortion_coeffs": COEFFS,
        "intrinsics": INTRINSICS,
        "resolution": [RAW_W, RAW_H],
        "rectification_matrix": np.eye(3).tolist(),
        "projection_matrix": PROJECTION,
    }
    (calib / "camchain-imucam-outdoor_day.yaml").write_text(yaml.safe_dump({"cam0": cam}))
    model = DistortedCamera(*INTRINSICS, "equidistant", tuple(COEFFS), RAW_W, RAW_H)
    xs, ys = np.meshgrid(np.arange(RAW_W, dtype=np.float64), np.arange(RAW_H, dtype=np.float64))
    rect = undistort_points(model, np.stack([xs.ravel(), ys.ravel()], 1), np.eye(3), np.array(PROJECTION))
    np.savetxt(calib / "outdoor_day_left_x_map.txt", rect[:, 0].reshape(RAW_H, RAW_W), fmt="%.4f")
    np.savetxt(calib / "outdoor_day_left_y_map.txt", rect[:, 1].reshape(RAW_H, RAW_W), fmt="%.4f")

    rng = np.random.default_rng(seed)
    t0, duration = 1.5e9, n_events / rate
    with h5py.File(folder / "outdoor_day1_data.hdf5", "w") as f:
        ds = f.create_dataset(
            "davis/left/events",
            shape=(n_events, 4),
            dtype=np.float64,
            chunks=(min(WRITE_CHUNK // 8, n_events), 4),
        )
        for a in range(0, n_events, WRITE_CHUNK):
            n = min(WRITE_CHUNK, n_events - a)
            t = t0 + (a + np.sort(rng.uniform(0, n, n))) / rate
            rows = np.column_stack(
                [rng.integers(0, RAW_W, n), rng.integers(0, RAW_H, n), t, rng.choice([-1.0, 1.0], n)]
            )
            ds[a : a + n] = rows
    n_depth, n_pose = int(duration * DEPTH_HZ) + 1, int(duration * POSE_HZ) + 1
    poses = np.tile(np.eye(4), (n_pose, 1, 1))
    poses[:, 2, 3] = np.linspace(0, 10 * duration, n_pose)
    with h5py.File(folder / "outdoor_day1_gt.hdf5", "w") as f:
        depth = f.create_dataset(
            "davis/left/depth_image_rect", shape=(n_depth, RAW_H, RAW_W), dtype=np.float32
        )
        for k in range(n_depth):
            depth[k] = rng.uniform(2, 30, (RAW_H, RAW_W)).astype(np.float32)
        f.create_dataset("davis/left/depth_image_rect_ts", data=t0 + np.arange(n_depth) / DEPTH_HZ)
        f.create_dataset("davis/left/pose", data=poses)
        f.create_dataset("davis/left/pose_ts", data=t0 + np.arange(n_pose) / POSE_HZ)
    return "outdoor_day1"


def _convert(cfg: dict, out: str) -> dict:
    """Child process: convert the one recording of ``cfg``; the report as a dict."""
    from dataclasses import asdict

    from evdepth.data.sources import mvsec
    from evdepth.data.sources.convert import convert_recording

    [(_, rec)] = mvsec.recordings(cfg)
    return asdict(convert_recording(rec, out, bin_duration=cfg["bin_duration"], bin_cap=cfg["bin_cap"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--events", type=int, default=3_000_000, help="events of the synthetic recording")
    parser.add_argument("--rate", type=float, default=230_000.0, help="event rate [events/s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="outputs/bench_convert.csv", help="CSV written (atomically)")
    args = parser.parse_args()

    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    from evdepth.atomic import write_csv_rows

    with tempfile.TemporaryDirectory(prefix="bench_convert_") as tmp:
        root = Path(tmp)
        started = time.perf_counter()
        sequence = write_recording(root / "mvsec", args.events, args.rate, args.seed)
        write_seconds = time.perf_counter() - started
        with initialize_config_module("evdepth.conf", version_base="1.3"):
            dcfg = compose("data", overrides=["dataset=mvsec", f"dataset.root={root / 'mvsec'}"]).dataset
        cfg = OmegaConf.to_container(dcfg, resolve=True)
        cfg["sequences"] = {"train": [], "val": [], "test": [sequence]}
        cfg["spans"] = {}
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(1) as pool:
            report = pool.apply(_convert, (cfg, str(root / "seq.h5")))
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        size_mb = (root / "seq.h5").stat().st_size / 2**20
    rate = report["events_per_second"]
    details = f"{args.events} events, {cfg['bin_duration']} s bins, chunk {cfg['chunk_events']}"
    rows = [
        {"metric": "events_per_second", "value": round(rate), "unit": "events/s", "details": details},
        {"metric": "convert_seconds", "value": round(report["seconds"], 2), "unit": "s", "details": details},
        {"metric": "peak_rss", "value": round(peak_mb, 1), "unit": "MiB", "details": "conversion process"},
        {"metric": "events_written", "value": report["events_written"], "unit": "events", "details": ""},
        {"metric": "events_outside", "value": report["events_outside"], "unit": "events", "details": "crop"},
        {"metric": "bins", "value": report["bins"], "unit": "bins", "details": ""},
        {"metric": "depth_frames", "value": report["depth_frames"], "unit": "frames", "details": ""},
        {"metric": "file_size", "value": round(size_mb, 1), "unit": "MiB", "details": "sequence file"},
        {
            "metric": "outdoor_day2_projected",
            "value": round(OUTDOOR_DAY2_EVENTS / rate / 60, 2),
            "unit": "min",
            "details": "150 M events at the measured rate",
        },
        {
            "metric": "write_input_seconds",
            "value": round(write_seconds, 2),
            "unit": "s",
            "details": "synthetic",
        },
    ]
    write_csv_rows(args.out, CSV_COLUMNS, rows)
    for row in rows:
        print(f"{row['metric']:>24}: {row['value']} {row['unit']}")
    print(f"CSV: {args.out}")


if __name__ == "__main__":
    main()
