"""The real-data user path end to end, one test per reader, as the README gives it: a small recording in the
dataset's published layout at the real sensor size (AEDAT4: the real DVXplorer file) -> ``evdepth-data`` ->
``evdepth-train experiment=<recipe>`` with a step budget -> ``evdepth-eval`` on the trained checkpoint ->
the printed tables and ``eval.json`` / ``tables.md``: finite values, the right sequences and frame counts.
MVSEC and UZH-FPV also from their published ROS bags (written with ``rosbags``), whose conversion must give
the very sequence files of the HDF5 / text files holding the same recording (every array equal).

The apps run in this process through their Hydra ``main`` (command-line overrides in ``sys.argv``), so the
configs are composed, validated and reported exactly as on the command line. The recipe values that may
change (bin length, spans, start offset, sequence lists) are read from the composed config, never assumed.
What keeps the tests cheap: one learning step of a 2-bin window (``loss.window=2``) on a batch of one
slice, the batched backend (no compiler), no MLflow (``logger=none``), evaluation of the first bins only.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from bag_writer import BagWriter
from hydra import compose, initialize_config_module
from omegaconf import DictConfig, OmegaConf
from source_helpers import (
    DAVIS346_H,
    DAVIS346_K,
    DAVIS346_W,
    DSEC_BASELINE,
    DSEC_H,
    DSEC_K,
    DSEC_W,
    StripeScene,
    davis346_camchain_fields,
    dsec_calibration_doc,
    fisheye_maps,
    raw_pixels,
    shared_data_file,
    write_dsec_sequence,
    write_mvsec,
    write_uzh_camchain,
    write_uzh_sequence,
)

from evdepth.apps import data as data_app
from evdepth.apps import eval as eval_app
from evdepth.apps import train as train_app
from evdepth.data.format import SequenceFile
from evdepth.data.sources.rosbag import ros_seconds

pytestmark = pytest.mark.slow  # 10-20 s each on 2 cores: three apps, a real-size recording

#: The loss window and CM base of these runs (bins): a 2-bin window keeps one learning step cheap.
WINDOW, BASE = 2, 1
#: Bins evaluated per sequence by evdepth-eval (3 windows).
EVAL_BINS = 6
#: Seconds of scene recorded per sequence (at 10 or 20 ms bins: 30 or 15 bins).
DURATION = 0.3
#: Each recording's clock starts here [s] (the files hold absolute times, as the real ones do).
T0 = 1000.0
#: The bag recordings' clock starts here [ROS ns]: a 2018 ROS time, as MVSEC's and UZH-FPV's are.
T0_ROS_NS = 1_540_000_000 * 10**9
#: Event messages per second of recording in the bags (the rpg DVS driver publishes at about 30 Hz).
MESSAGES_PER_SECOND = 30

CHEAP_TRAIN = [
    "logger=none",
    "backend=batched",
    f"loss.window={WINDOW}",
    f"loss.base={BASE}",
    f"data.slice_len={WINDOW}",
    "data.batch_size=1",
    "data.num_workers=0",
    "data.generate_workers=0",
    "trainer.max_steps=1",
    "trainer.limit_val_batches=1",
    "trainer.enable_progress_bar=false",
    "trainer.enable_model_summary=false",
    "trainer.log_every_n_steps=1",
    "callbacks=minimal",
    # The recipes' evaluations during training (after it; UZH-FPV's held-out curve at its start and end):
    # one window of one sequence each (evdepth-eval gives the tables).
    f"evaluate.max_bins={WINDOW}",
    "evaluate.sequences=1",
    "evaluate.max_image_windows=1",
    f"evaluate.curve.max_bins={WINDOW}",
    "threads=2",
]
CHEAP_EVAL = [
    "backend=batched",
    f"loss.window={WINDOW}",
    f"loss.base={BASE}",
    f"max_bins={EVAL_BINS}",
    "device=cpu",
    "progress=false",
    "num_workers=0",
    "images.max_windows=1",
    "images.scale=1",
    "threads=2",
]


def compose_recipe(name: str, overrides: list[str]) -> DictConfig:
    """The resolved train config of ``experiment=<name>`` (to read the recipe's values)."""
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=[f"experiment={name}", *overrides])
    return OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))


def run_app(main: Callable[[], None], command: str, args: list[str], monkeypatch, capsys) -> str:
    """Run an app's Hydra ``main`` as ``<command> <args>`` would; returns what it printed."""
    monkeypatch.setattr(sys, "argv", [command, *args])
    capsys.readouterr()
    try:
        main()
    except SystemExit as stop:
        captured = capsys.readouterr()
        pytest.fail(f"{command} exited with {stop.code}: {captured.err[-2000:]}")
    captured = capsys.readouterr()
    sys.stdout.write(captured.out)  # shown with the test's output on a failure
    return captured.out


def convert_train_evaluate(
    tmp_path: Path,
    monkeypatch,
    capsys,
    train_args: list[str],
    dataset: list[str],
    eval_args: list[str] | None = None,
) -> tuple[str, dict, str]:
    """``evdepth-data <dataset>`` (the dataset group and its overrides), ``evdepth-train <train_args>
    <dataset>`` (the recipe first, e.g. ``experiment=mvsec``), then ``evdepth-eval`` of its last checkpoint
    on the same dataset (plus ``eval_args``). Returns evdepth-eval's printed text, eval.json and tables.md."""
    cache = f"cache_root={tmp_path / 'cache'}"
    out = run_app(
        data_app.main,
        "evdepth-data",
        [
            *dataset,
            cache,
            "num_workers=0",
            "progress=false",
            "preview.scale=1",
            f"hydra.run.dir={tmp_path / 'data'}",
        ],
        monkeypatch,
        capsys,
    )
    assert "generated" in out and "preview" in out
    train_dir = tmp_path / "train"
    # A recipe selects its dataset group and takes the folder as data_root (in train_args), as in the README.
    recipe = any(a.startswith("experiment=") for a in train_args)
    recipe_dataset = [o for o in dataset if not (recipe and o.startswith(("dataset=", "dataset.root=")))]
    out = run_app(
        train_app.main,
        "evdepth-train",
        [*train_args, *recipe_dataset, cache, *CHEAP_TRAIN, f"hydra.run.dir={train_dir}"],
        monkeypatch,
        capsys,
    )
    ckpt = train_dir / "checkpoints" / "last.ckpt"
    assert f"checkpoint: {ckpt}" in out and ckpt.is_file()
    eval_dir = tmp_path / "eval"
    printed = run_app(
        eval_app.main,
        "evdepth-eval",
        [f"ckpt={ckpt}", *dataset, cache, *CHEAP_EVAL, *(eval_args or []), f"hydra.run.dir={eval_dir}"],
        monkeypatch,
        capsys,
    )
    document = json.loads((eval_dir / "eval.json").read_text())
    tables = eval_dir / "tables.md"
    return printed, document, tables.read_text() if tables.is_file() else ""


def convert(tmp_path: Path, monkeypatch, capsys, dataset: list[str]) -> Path:
    """``evdepth-data <dataset>`` into ``tmp_path/cache`` (returned)."""
    cache = tmp_path / "cache"
    out = run_app(
        data_app.main,
        "evdepth-data",
        [*dataset, f"cache_root={cache}", "num_workers=0", "progress=false", "preview.scale=1"]
        + [f"hydra.run.dir={tmp_path / 'data'}"],
        monkeypatch,
        capsys,
    )
    assert "generated" in out
    return cache


def converted_files(cache: Path) -> dict[str, Path]:
    """The sequence files of a dataset cache by the recording each was converted from."""
    files = {}
    for path in sorted(cache.rglob("seq_*.h5")):
        with h5py.File(path, "r") as f:
            files[json.loads(f.attrs["provenance"])["recording"]] = path
    return files


def assert_same_sequence_files(a: Path, b: Path) -> None:
    """Every dataset of the sequence files ``a`` and ``b`` (events, bins, raw pixels, GT depth and poses) is
    equal, and so are the file attributes but the provenance (which names the files converted)."""

    def contents(path: Path) -> tuple[dict[str, np.ndarray], dict]:
        arrays = {}

        def keep(name: str, node) -> None:
            if isinstance(node, h5py.Dataset):
                arrays[name] = node[()]

        with h5py.File(path, "r") as f:
            f.visititems(keep)
            attrs = {k: v for k, v in f.attrs.items() if k != "provenance"}
        return arrays, attrs

    (left, left_attrs), (right, right_attrs) = contents(a), contents(b)
    assert sorted(left) == sorted(right) and left_attrs.keys() == right_attrs.keys()
    for key, value in left_attrs.items():
        np.testing.assert_array_equal(value, right_attrs[key], err_msg=key)
    for name, value in left.items():
        np.testing.assert_array_equal(value, right[name], err_msg=name)


def bag_clock(t: np.ndarray) -> np.ndarray:
    """ROS times [ns] of times ``t`` [s] after :data:`T0_ROS_NS`, on the cameras' microsecond clock."""
    return T0_ROS_NS + np.round(np.asarray(t) * 1e6).astype(np.int64) * 1000


def write_event_messages(bag: BagWriter, topic: str, t_ns: np.ndarray, x, y, on) -> None:
    """The events as ``dvs_msgs/EventArray`` messages of :data:`MESSAGES_PER_SECOND` (whole events each)."""
    span_s = (int(t_ns[-1]) - int(t_ns[0])) / 1e9
    for part in np.array_split(np.arange(len(t_ns)), max(1, round(span_s * MESSAGES_PER_SECOND))):
        if len(part):
            bag.event_array(topic, t_ns[part], x[part], y[part], on[part])


def assert_finite_figures(document: dict) -> None:
    """Every figure of eval.json (metrics, baseline, GT-flow reference, table cells) is finite."""
    for group in ("metrics", "baseline", "reference_gt_flow"):
        for key, value in document[group].items():
            assert math.isfinite(value), f"{group}/{key} = {value}"
    assert {"cm_loss", "rsat"} <= set(document["metrics"])
    for table in document["tables"]:
        for row in table["rows"]:
            if str(row[0]).startswith("published"):
                continue  # the paper's own figures, printed beside ours (blank where it reports none)
            for column, value in zip(table["columns"], row, strict=True):
                if isinstance(value, str) or (column == "factor" and "constant depth" in row):
                    continue  # labels; the constant depth has no scale factor of its own
                assert value is not None and math.isfinite(value), (table["title"], column, row)


def assert_printed_like_the_json(printed: str, document: dict) -> None:
    """The metric table evdepth-eval printed holds eval.json's figures (model and baseline columns)."""
    rows = {line.split()[0]: line.split()[2:] for line in printed.splitlines() if len(line.split()) >= 3}
    for key in ("cm_loss", "rsat"):
        model, baseline = document["metrics"][key], document["baseline"][key]
        assert rows[key][:2] == [f"{model:.4f}", f"{baseline:.4f}"], (key, rows.get(key))


def sequence_names(document: dict) -> list[str]:
    """The recording each evaluated sequence file was converted from (its provenance)."""
    names = []
    for path in document["sequences"]:
        with h5py.File(path, "r") as f:
            names.append(json.loads(f.attrs["provenance"])["recording"])
    return names


def frames_with_gt(
    frame_times: np.ndarray, t_start: float, bin_duration: float, n_bins: int, timing: str
) -> int:
    """Frames scored among the first ``n_bins`` bins: the distinct edges 1 .. n_bins the GT frames land on
    (``timing``, the dataset's ``gt_timing``: ``bin_end``, the end of the bin whose span holds the frame's
    time; ``nearest_edge``, the nearest edge)."""
    offsets = (np.asarray(frame_times) - t_start) / bin_duration
    edges = np.floor(offsets).astype(int) + 1 if timing == "bin_end" else np.round(offsets).astype(int)
    edges = np.unique(edges)
    return int(np.count_nonzero((edges >= 1) & (edges <= n_bins)))


# --- MVSEC


def mvsec_convert_train_evaluate(
    run: Path, monkeypatch, capsys, root: Path, cfg, depth_times: dict[str, tuple[float, np.ndarray]]
) -> tuple[str, dict, str, int]:
    """``experiment=mvsec`` on the recording in ``root`` (:func:`convert_train_evaluate`), checked to have
    evaluated the recipe's test sequences and every GT frame of them (``depth_times``: sequence -> (start
    [s], depth frame times [s])); returns (printed, eval document, tables, that frame count)."""
    printed, document, tables = convert_train_evaluate(
        run,
        monkeypatch,
        capsys,
        ["experiment=mvsec", f"data_root={root}"],
        ["dataset=mvsec", f"dataset.root={root}"],
    )
    assert sequence_names(document) == list(cfg.sequences.test)
    expected = sum(
        frames_with_gt(times, start, cfg.bin_duration, EVAL_BINS, cfg.gt_timing)
        for start, times in depth_times.values()
    )
    assert expected > 0 and document["n_frames"] == expected
    return printed, document, tables, expected


def test_mvsec_recipe_end_to_end(tmp_path, monkeypatch, capsys):
    root = tmp_path / "mvsec"
    cfg = compose_recipe("mvsec", [f"data_root={root}"]).dataset
    assert (cfg.raw_height, cfg.raw_width) == (DAVIS346_H, DAVIS346_W)
    raw_to_rect, rect_to_raw = fisheye_maps(DAVIS346_K, DAVIS346_H, DAVIS346_W)
    scene = StripeScene(DAVIS346_H, DAVIS346_W, fx=float(DAVIS346_K[0, 0]))
    # MVSEC's depth maps at 20 Hz (from 24 ms in: no time midway between two bin edges), poses at 100 Hz.
    depth_first, depth_period, pose_period = 0.024, 0.05, 0.01
    depth_times = {}
    for seed, sequence in enumerate([*cfg.sequences.train, *cfg.sequences.test]):
        # The scene starts where the recipe's span does (outdoor_day2: 45 s after the first event), after
        # one lone first event.
        lead = float(cfg.spans[sequence][0]) if sequence in cfg.spans else 0.0
        start = T0 + lead
        t, x, y, p = scene.events(start, DURATION, seed)
        xr, yr, inside = raw_pixels(rect_to_raw, x, y)
        events = np.column_stack([xr, yr, t, p])[inside]
        if lead:
            events = np.vstack([[DAVIS346_W // 2, DAVIS346_H // 2, T0, 1], events])
        times = start + depth_first + depth_period * np.arange(int(DURATION / depth_period))
        depth = np.repeat(scene.depth()[None], len(times), axis=0)
        depth[:, :20] = np.nan  # no lidar return above the horizon
        pose_ts = start + pose_period * np.arange(int(DURATION / pose_period) + 1)
        write_mvsec(
            root,
            sequence,
            events,
            depth,
            times,
            scene.camera_to_world(pose_ts, start),
            pose_ts,
            camchain_fields=davis346_camchain_fields(),
            maps=(raw_to_rect[..., 0], raw_to_rect[..., 1]),
        )
        if sequence in cfg.sequences.test:
            depth_times[sequence] = (start, times)

    printed, document, tables, expected = mvsec_convert_train_evaluate(
        tmp_path, monkeypatch, capsys, root, cfg, depth_times
    )
    [table] = document["tables"]
    assert table["title"].startswith(f"Table 1: depth MAE [m], per-frame median scaling ({expected} frames")
    # One column group per test sequence and one of all frames (the paper's layout), at 10 / 20 / 30 m.
    groups = [*cfg.sequences.test, "all frames"]
    assert table["columns"] == ["method", "pixels", *(f"{g} {c} m" for g in groups for c in (10, 20, 30))]
    ours = [tuple(row[:2]) for row in table["rows"] if not row[0].startswith("published")]
    assert ours == [
        ("model", "masked by events"),
        ("model", "dense"),
        ("constant depth", "masked by events"),
        ("constant depth", "dense"),
    ]
    assert_finite_figures(document)
    assert_printed_like_the_json(printed, document)
    assert table["title"] in printed and "### Table 1" in tables


def test_mvsec_recipe_on_the_published_bags_gives_the_hdf5_dataset(tmp_path, monkeypatch, capsys):
    """MVSEC's bags (<seq>_data.bag, <seq>_gt.bag, found by their names) through the recipe end to end, and
    the same recording as the HDF5 files MVSEC's tool writes from them (event and pose times
    ``ts.to_sec()``) converts to the same sequence files."""
    hdf5_root, bag_root = tmp_path / "hdf5", tmp_path / "bags"
    cfg = compose_recipe("mvsec", [f"data_root={bag_root}"]).dataset
    assert cfg.format is None  # the format is what the folder holds
    topics = cfg.bag_topics
    raw_to_rect, rect_to_raw = fisheye_maps(DAVIS346_K, DAVIS346_H, DAVIS346_W)
    scene = StripeScene(DAVIS346_H, DAVIS346_W, fx=float(DAVIS346_K[0, 0]))
    depth_first, depth_period, pose_period = 0.024, 0.05, 0.01
    depth_times = {}
    for seed, sequence in enumerate([*cfg.sequences.train, *cfg.sequences.test]):
        lead = float(cfg.spans[sequence][0]) if sequence in cfg.spans else 0.0
        t, x, y, p = scene.events(lead, DURATION, seed)
        xr, yr, inside = raw_pixels(rect_to_raw, x, y)
        t_ns, xr, yr, on = bag_clock(t[inside]), xr[inside], yr[inside], p[inside] > 0
        if lead:  # one lone first event, the span starting `lead` seconds after it
            t_ns = np.concatenate([[T0_ROS_NS], t_ns])
            xr, yr = np.concatenate([[DAVIS346_W // 2], xr]), np.concatenate([[DAVIS346_H // 2], yr])
            on = np.concatenate([[True], on])
        depth_ns = bag_clock(lead + depth_first + depth_period * np.arange(int(DURATION / depth_period)))
        depth = scene.depth()
        depth[:, :20] = np.nan
        pose_ns = bag_clock(lead + pose_period * np.arange(int(DURATION / pose_period) + 1))
        poses = scene.camera_to_world(ros_seconds(pose_ns), ros_seconds(T0_ROS_NS) + lead)
        # The HDF5 files as mvsec_h5py.py writes them from the bags: times ts.to_sec(), p = 2 polarity - 1.
        events = np.column_stack([xr, yr, ros_seconds(t_ns), np.where(on, 1.0, -1.0)])
        paths = write_mvsec(
            hdf5_root,
            sequence,
            events,
            np.repeat(depth[None], len(depth_ns), axis=0),
            ros_seconds(depth_ns),
            poses,
            ros_seconds(pose_ns),
            camchain_fields=davis346_camchain_fields(),
            maps=(raw_to_rect[..., 0], raw_to_rect[..., 1]),
        )
        folder = bag_root / paths["calib"].parent.name
        shutil.copytree(paths["calib"], folder / paths["calib"].name, dirs_exist_ok=True)
        with BagWriter(folder / f"{sequence}_data.bag") as bag:
            write_event_messages(bag, topics.events, t_ns, xr, yr, on)
        with BagWriter(folder / f"{sequence}_gt.bag") as bag:
            for stamp in depth_ns:
                bag.depth(topics.depth, int(stamp), depth)
            for stamp, pose in zip(pose_ns, poses, strict=True):
                bag.pose(topics.pose, int(stamp), tuple(pose[:3, 3]), (0.0, 0.0, 0.0, 1.0))
        if sequence in cfg.sequences.test:
            depth_times[sequence] = (ros_seconds(T0_ROS_NS) + lead, ros_seconds(depth_ns))

    printed, document, tables, _ = mvsec_convert_train_evaluate(
        tmp_path / "run", monkeypatch, capsys, bag_root, cfg, depth_times
    )
    assert_finite_figures(document)
    assert_printed_like_the_json(printed, document)
    assert "### Table 1" in tables
    from_bags = converted_files(tmp_path / "run" / "cache")
    from_hdf5 = converted_files(
        convert(tmp_path / "hdf5_run", monkeypatch, capsys, ["dataset=mvsec", f"dataset.root={hdf5_root}"])
    )
    assert sorted(from_bags) == sorted(from_hdf5) == sorted([*cfg.sequences.train, *cfg.sequences.test])
    for name, path in from_bags.items():
        with h5py.File(path, "r") as f:
            provenance = json.loads(f.attrs["provenance"])
        assert provenance["format"] == "bag", provenance
        assert_same_sequence_files(path, from_hdf5[name])


# --- DSEC


def test_dsec_recipe_end_to_end(tmp_path, monkeypatch, capsys):
    root = tmp_path / "dsec"
    full = compose_recipe("dsec", [f"data_root={root}"]).dataset
    assert (full.height, full.width) == (DSEC_H, DSEC_W)
    # Three of the recipe's sequences: one to train on, one moved to validation (where Table 2 is scored,
    # as the README says), one of the benchmark's test sequences (events only).
    train, val, test = full.sequences.train[0], full.sequences.train[1], full.sequences.test[0]
    sequences = f"dataset.sequences={{train: [{train}], val: [{val}], test: [{test}]}}"
    K = (DSEC_K[0, 0], DSEC_K[1, 1], DSEC_K[0, 2], DSEC_K[1, 2])
    calibration = dsec_calibration_doc(K, K, 1 / DSEC_BASELINE, (DSEC_W, DSEC_H), (DSEC_W, DSEC_H))
    # Zero distortion, R = I, the same K: the rectify map is the identity.
    xs, ys = np.meshgrid(np.arange(DSEC_W, dtype=np.float32), np.arange(DSEC_H, dtype=np.float32))
    rectify_map = np.stack([xs, ys], axis=-1)
    scene = StripeScene(DSEC_H, DSEC_W, fx=float(DSEC_K[0, 0]))
    disparity = np.round(DSEC_K[0, 0] * DSEC_BASELINE / scene.depth() * 256).astype(np.uint16)
    t_offset = int(T0 * 1e6)
    frame_first_us, frame_period_us = 33_000, 100_000  # DSEC's disparity maps at 10 Hz
    frame_times = {}
    for seed, (split, name) in enumerate((("train", train), ("train", val), ("test", test))):
        t, x, y, p = scene.events(0.0, DURATION, seed)
        t_us = np.round(t * 1e6).astype(np.int64)
        events = np.column_stack([t_us, x.astype(np.int64), y.astype(np.int64), (p > 0).astype(np.int64)])
        frames = None
        if split == "train":
            stamps = t_offset + frame_first_us + frame_period_us * np.arange(3)
            frames = [(int(s), disparity) for s in stamps]
            frame_times[name] = (int(t_us[0]) + t_offset, stamps)
        write_dsec_sequence(root / split / name, events, t_offset, rectify_map, calibration, frames)

    dataset = ["dataset=dsec", f"dataset.root={root}", sequences]
    # Table 2's two steps: the "approx." ratio from the training split, then the scores on validation.
    printed, document, _ = convert_train_evaluate(
        tmp_path / "ratio",
        monkeypatch,
        capsys,
        ["experiment=dsec", f"data_root={root}"],
        dataset,
        ["split=train"],
    )
    ratio = document["metrics"]["disp_ratio_estimate"]
    assert math.isfinite(ratio) and ratio > 0 and "approx. ratio estimated" in printed
    eval_dir = tmp_path / "val_eval"
    ckpt = tmp_path / "ratio" / "train" / "checkpoints" / "last.ckpt"
    printed = run_app(
        eval_app.main,
        "evdepth-eval",
        [
            f"ckpt={ckpt}",
            *dataset,
            f"cache_root={tmp_path / 'ratio' / 'cache'}",
            *CHEAP_EVAL,
            "split=val",
            f"disparity.approx_ratio={ratio}",
            f"hydra.run.dir={eval_dir}",
        ],
        monkeypatch,
        capsys,
    )
    document = json.loads((eval_dir / "eval.json").read_text())
    assert sequence_names(document) == [val]
    start_us, stamps = frame_times[val]
    expected = frames_with_gt(stamps / 1e6, start_us / 1e6, full.bin_duration, EVAL_BINS, full.gt_timing)
    assert expected > 0 and document["n_frames"] == document["n_disparity_frames"] == expected
    depth_table, disparity_table = document["tables"]
    assert disparity_table["title"].startswith(f"Table 2: disparity ({expected} frames")
    # Every scale mode for the model; the constant depth has no training-split ratio of its own.
    # The rule's key (each row's label names its rule after a colon); the paper's published rows apart.
    rows = [
        (row[0].split(":")[0], row[1])
        for row in disparity_table["rows"]
        if not str(row[0]).startswith("published")
    ]
    assert rows == [
        ("best", "model"),
        ("best", "constant depth"),
        ("approx.", "model"),
        ("median", "model"),
        ("median", "constant depth"),
    ]
    assert_finite_figures(document)
    assert_printed_like_the_json(printed, document)
    assert disparity_table["title"] in printed and depth_table["title"] in printed
    assert "### Table 2" in (eval_dir / "tables.md").read_text()


# --- UZH-FPV


def uzh_fpv_convert_train_evaluate(
    run: Path, monkeypatch, capsys, root: Path, sequences: str, val: list[str]
) -> tuple[str, dict]:
    """``experiment=uzh_fpv`` on the recording in ``root`` (:func:`convert_train_evaluate`), evaluated on
    its ``val`` flights, checked to have scored their windows (no GT depth: no frames, no tables) with
    finite figures; returns (printed, eval document)."""
    printed, document, tables = convert_train_evaluate(
        run,
        monkeypatch,
        capsys,
        ["experiment=uzh_fpv", f"data_root={root}"],
        ["dataset=uzh_fpv", f"dataset.root={root}", sequences],
        ["split=val"],
    )
    assert sequence_names(document) == val
    assert document["n_frames"] == 0 and document["tables"] == [] and tables == ""
    assert document["n_windows"] == len(val) * (EVAL_BINS // WINDOW)
    assert_finite_figures(document)
    return printed, document


def test_uzh_fpv_recipe_end_to_end(tmp_path, monkeypatch, capsys):
    root = tmp_path / "uzh_fpv"
    full = compose_recipe("uzh_fpv", [f"data_root={root}"]).dataset
    assert (full.raw_height, full.raw_width) == (DAVIS346_H, DAVIS346_W)
    # One training flight and the recipe's held-out flight(s) (pose GT only: no depth tables).
    train, val = full.sequences.train[0], list(full.sequences.val)
    sequences = f"dataset.sequences={{train: [{train}], val: [{', '.join(val)}], test: []}}"
    fu, fv, pu, pv = DAVIS346_K[0, 0], DAVIS346_K[1, 1], DAVIS346_K[0, 2], DAVIS346_K[1, 2]
    T_cam_imu = np.eye(4)
    T_cam_imu[:3, 3] = [0.0, 0.02, -0.01]
    write_uzh_camchain(
        root / full.calibration / "camchain-imucam-indoor_forward_calib_davis.yaml",
        (fu, fv, pu, pv),
        (DAVIS346_W, DAVIS346_H),
        T_cam_imu,
    )
    _, rect_to_raw = fisheye_maps(DAVIS346_K, DAVIS346_H, DAVIS346_W)
    scene = StripeScene(DAVIS346_H, DAVIS346_W, fx=float(fu))
    for seed, name in enumerate([train, *val]):
        # One lone first event, then the scene from the recipe's start offset (the take-off left out).
        start = T0 + float(full.start_offset)
        t, x, y, p = scene.events(start, DURATION, seed)
        xr, yr, inside = raw_pixels(rect_to_raw, x, y)
        events = np.column_stack([t, xr, yr, (p > 0).astype(int)])[inside]
        events = np.vstack([[T0, DAVIS346_W // 2, DAVIS346_H // 2, 1], events])
        gt_t = start + 0.05 * np.arange(-2, int(DURATION / 0.05) + 3)  # the Leica at 20 Hz
        position = scene.camera_to_world(gt_t, start)[:, :3, 3]
        quaternion = np.tile([0.0, 0.0, 0.0, 1.0], (len(gt_t), 1))
        write_uzh_sequence(
            root / name, events, np.column_stack([np.arange(len(gt_t)), gt_t, position, quaternion])
        )

    printed, document = uzh_fpv_convert_train_evaluate(tmp_path, monkeypatch, capsys, root, sequences, val)
    assert_printed_like_the_json(printed, document)
    # The recipe's held-out learning curve ran on the flight without GT depth: at the start and the end.
    curve = (tmp_path / "train" / "heldout_curve.csv").read_text().splitlines()
    assert [line.split(",")[1] for line in curve[1:]] == ["0", "1"]


def test_uzh_fpv_recipe_on_the_published_bags_gives_the_text_dataset(tmp_path, monkeypatch, capsys):
    """UZH-FPV's bags (<sequence>.bag: /dvs/events, /groundtruth/pose; the flight without GT has no pose
    topic) through the recipe end to end, and the same flights as events.txt / groundtruth.txt (times as
    the exact decimals of the ROS times) convert to the same sequence files."""
    text_root, bag_root = tmp_path / "text", tmp_path / "bags"
    full = compose_recipe("uzh_fpv", [f"data_root={bag_root}"]).dataset
    topics = full.bag_topics
    train = [name for name in full.sequences.train if not name.endswith("_with_gt")][0]  # a flight without GT
    val = list(full.sequences.val)
    sequences = f"dataset.sequences={{train: [{train}], val: [{', '.join(val)}], test: []}}"
    fu, fv, pu, pv = DAVIS346_K[0, 0], DAVIS346_K[1, 1], DAVIS346_K[0, 2], DAVIS346_K[1, 2]
    T_cam_imu = np.eye(4)
    T_cam_imu[:3, 3] = [0.0, 0.02, -0.01]
    for root in (text_root, bag_root):
        write_uzh_camchain(
            root / full.calibration / "camchain-imucam-indoor_forward_calib_davis.yaml",
            (fu, fv, pu, pv),
            (DAVIS346_W, DAVIS346_H),
            T_cam_imu,
        )
    _, rect_to_raw = fisheye_maps(DAVIS346_K, DAVIS346_H, DAVIS346_W)
    scene = StripeScene(DAVIS346_H, DAVIS346_W, fx=float(fu))
    bag_root.mkdir(exist_ok=True)
    for seed, name in enumerate([train, *val]):
        lead = float(full.start_offset)
        t, x, y, p = scene.events(lead, DURATION, seed)
        xr, yr, inside = raw_pixels(rect_to_raw, x, y)
        t_ns = np.concatenate([[T0_ROS_NS], bag_clock(t[inside])])
        xr = np.concatenate([[DAVIS346_W // 2], xr[inside]])
        yr = np.concatenate([[DAVIS346_H // 2], yr[inside]])
        on = np.concatenate([[True], p[inside] > 0])
        gt_ns = bag_clock(lead + 0.05 * np.arange(-2, int(DURATION / 0.05) + 3))  # the Leica at 20 Hz
        position = scene.camera_to_world(ros_seconds(gt_ns), ros_seconds(T0_ROS_NS) + lead)[:, :3, 3]
        quaternion = np.tile([0.0, 0.0, 0.0, 1.0], (len(gt_ns), 1))
        with_gt = name.endswith("_with_gt")
        # events.txt with each ROS time's exact decimal (microseconds), groundtruth.txt with its float.
        events = np.column_stack([ros_seconds(t_ns), xr, yr, on.astype(int)])
        groundtruth = np.column_stack([np.arange(len(gt_ns)), ros_seconds(gt_ns), position, quaternion])
        write_uzh_sequence(text_root / name, events, groundtruth)
        if not with_gt:
            (text_root / name / "groundtruth.txt").unlink()
        with BagWriter(bag_root / f"{name}.bag") as bag:
            write_event_messages(bag, topics.events, t_ns, xr, yr, on)
            if with_gt:
                for stamp, row in zip(gt_ns, groundtruth, strict=True):
                    bag.pose(topics.pose, int(stamp), tuple(row[2:5]), tuple(row[5:9]))

    uzh_fpv_convert_train_evaluate(tmp_path / "run", monkeypatch, capsys, bag_root, sequences, val)
    from_bags = converted_files(tmp_path / "run" / "cache")
    from_text = converted_files(
        convert(
            tmp_path / "text_run",
            monkeypatch,
            capsys,
            ["dataset=uzh_fpv", f"dataset.root={text_root}", sequences],
        )
    )
    assert sorted(from_bags) == sorted(from_text) == sorted([train, *val])
    for name, path in from_bags.items():
        with h5py.File(path, "r") as f:
            provenance = json.loads(f.attrs["provenance"])
            assert ("gt/cam_pose" in f) == name.endswith("_with_gt")
        assert provenance["format"] == "bag", provenance
        assert_same_sequence_files(path, from_text[name])


# --- AEDAT4


def test_aedat4_recording_end_to_end(tmp_path, monkeypatch, capsys):
    recording = shared_data_file("dvxplorer_sample.aedat4")
    # The DVXplorer Lite's 320 x 240 sensor, subsampled 2x to the paper's drone input of 160 x 120 (the
    # dataset config's size, which subsample=4 reaches from the DVXplorer's 640 x 480).
    dataset = ["dataset=aedat4", f"dataset.path={recording}", "dataset.subsample=2"]
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=dataset).dataset
    assert (cfg.height, cfg.width) == (None, None)  # the size comes from the sensor: 160 x 120 here
    # No recipe ships for one's own camera: the README's line, the default offline schedule; the recording is
    # the only split (dataset.split), so training evaluates on it.
    printed, document, tables = convert_train_evaluate(
        tmp_path, monkeypatch, capsys, ["evaluate.split=train"], dataset, ["split=train"]
    )
    assert sequence_names(document) == ["dvxplorer_sample"]
    with SequenceFile(document["sequences"][0], check="index") as sf:
        assert (sf.height, sf.width) == (120, 160)  # the 320 x 240 sensor subsampled 2x
    assert document["n_frames"] == 0 and document["tables"] == [] and tables == ""
    assert document["n_windows"] == EVAL_BINS // WINDOW
    assert_finite_figures(document)
    assert_printed_like_the_json(printed, document)
