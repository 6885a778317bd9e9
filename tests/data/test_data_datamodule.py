"""Slices, lockstep batches and the Lightning datamodule over sequence files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evdepth.data import generated
from evdepth.data.datamodule import ClipDataset, EventDataModule, collate_clips
from evdepth.data.format import write_sequence
from evdepth.errors import EvdepthInputError
from evdepth.events.augment import AugmentConfig
from evdepth.events.bin_time import is_empty_bin
from evdepth.events.frames import count_frame

H, W = 16, 20


@pytest.fixture
def files(tmp_path, make_sequence):
    """Three sequences of 24, 24 and 31 bins (with GT), ~30 events per bin."""
    return [
        write_sequence(tmp_path / f"s{i}.h5", make_sequence(n_bins=n, seed=i))
        for i, n in enumerate((24, 24, 31))
    ]


def test_eval_slices_are_deterministic_and_cover_each_file(files, make_sequence):
    ds = ClipDataset(files, slice_len=10)
    assert len(ds) == 2 + 2 + 3
    seq = make_sequence(n_bins=31, seed=2)
    clip = ds[6]  # third slice of the third file: bins 20..29
    assert clip.n_bins == 10
    for j in range(10):
        a, b = seq.bins.offsets[20 + j], seq.bins.offsets[21 + j]
        np.testing.assert_array_equal(clip.events[j].t, seq.events.t[a:b])
        ev = seq.events[a:b]
        expected = count_frame(ev.x, ev.y, ev.p, H, W) * (0.0 if is_empty_bin(ev.t) else 1.0)
        np.testing.assert_array_equal(clip.frames[j], expected)
    np.testing.assert_array_equal(clip.depth, seq.depth[20:31])
    np.testing.assert_array_equal(clip.flow, seq.flow[20:30])
    np.testing.assert_array_equal(clip.t_edges, seq.bins.t_edges[20:31])
    np.testing.assert_array_equal(ds[6].frames, clip.frames)  # deterministic


def test_random_slices_stay_inside_and_vary(files):
    ds = ClipDataset(files, slice_len=10, random_slices=True, seed=1)
    starts = {ds.slice_start(6) for _ in range(50)}
    assert all(f == 2 and 0 <= s <= 21 for f, s in starts) and len(starts) > 5
    a, b = (ClipDataset(files, 10, True, seed=1) for _ in range(2))
    assert [a.slice_start(i % 7) for i in range(20)] == [b.slice_start(i % 7) for i in range(20)]
    c = ClipDataset(files, 10, True, seed=2)
    assert [a.slice_start(6) for _ in range(20)] != [c.slice_start(6) for _ in range(20)]


def test_augmentation_is_applied_consistently(files):
    plain = ClipDataset(files, slice_len=10)[0]
    flipped = ClipDataset(files, slice_len=10, augment_cfg=AugmentConfig(1.0, 0.0, 0.0))[0]
    np.testing.assert_array_equal(flipped.frames, plain.frames[:, ::-1])
    np.testing.assert_array_equal(flipped.events[3].p, -plain.events[3].p)
    mirrored = ClipDataset(files, slice_len=10, augment_cfg=AugmentConfig(0.0, 1.0, 0.0))[0]
    np.testing.assert_array_equal(mirrored.depth, plain.depth[..., ::-1])
    assert mirrored.K[0, 2] == pytest.approx(W - 1 - plain.K[0, 2])


def test_collate_clips_shapes_and_windows(files):
    ds = ClipDataset(files, slice_len=20)
    clips = [ds[0], ds[1], ds[2]]
    batch = collate_clips(clips, window=10)
    assert batch.frames.shape == (3, 20, 2, H, W) and batch.frames.dtype == torch.float32
    assert batch.K.shape == (3, 3, 3) and batch.depth.shape == (3, 21, H, W)
    assert batch.rel_pose.shape == (3, 20, 6) and batch.flow.shape == batch.flow_bwd.shape == (3, 20, 2, H, W)
    assert batch.t_edges.shape == (3, 21) and batch.t_edges.dtype == torch.float64
    assert len(batch.windows) == 2
    for w, eb in enumerate(batch.windows):
        assert (eb.B, eb.T) == (3, 10)
        # Window w of slice b holds exactly the events of bins 10 w .. 10 w + 9 (the non-empty ones).
        counts = eb.counts()
        for b, clip in enumerate(clips):
            expected = [0 if is_empty_bin(ev.t) else len(ev) for ev in clip.events[10 * w : 10 * w + 10]]
            assert counts[b].tolist() == expected
        assert torch.all((eb.z >= eb.bin) & (eb.z <= eb.bin + 1))
    np.testing.assert_array_equal(batch.frames[1].numpy(), clips[1].frames)
    assert batch.to("cpu").windows[1].xy.shape == batch.windows[1].xy.shape


def test_collate_errors(files):
    ds = ClipDataset(files, slice_len=20)
    with pytest.raises(EvdepthInputError, match=r"'slice_len'.*multiple of window=8"):
        collate_clips([ds[0]], window=8)
    short = ClipDataset(files, slice_len=10)[0]
    with pytest.raises(EvdepthInputError, match=r"clips\[1\]"):
        collate_clips([ds[0], short], window=10)
    no_gt = ds[1]
    no_gt.depth = None
    with pytest.raises(EvdepthInputError, match=r"clips\[1\]\.depth"):
        collate_clips([ds[0], no_gt], window=10)


def test_datamodule_lockstep_batches_with_workers(files):
    dm = EventDataModule(
        {"train": files, "val": files[:1]}, slice_len=10, window=5, batch_size=2, num_workers=2, seed=3
    )
    dm.setup("fit")
    batches = list(dm.train_dataloader())
    assert len(batches) == 7 // 2  # 7 slices, incomplete last batch dropped
    for b in batches:
        assert b.frames.shape == (2, 10, 2, H, W) and len(b.windows) == 2
        assert all((w.B, w.T) == (2, 5) for w in b.windows)
        # Training loads only the small GT by default; evaluation loads all of it.
        assert b.depth.shape == (2, 11, H, W) and b.rel_pose.shape == (2, 10, 6) and b.flow is None
    val = list(dm.val_dataloader())
    assert [v.batch_size for v in val] == [2]
    assert val[0].flow.shape == val[0].flow_bwd.shape == (2, 10, 2, H, W)
    np.testing.assert_array_equal(val[0].frames[1].numpy(), ClipDataset(files[:1], 10)[1].frames)


def test_datamodule_config_errors(files):
    with pytest.raises(EvdepthInputError, match=r"'slice_len'.*multiple of window=10"):
        EventDataModule({"train": files}, slice_len=25, window=10)
    with pytest.raises(EvdepthInputError, match="'batch_size'"):
        EventDataModule({"train": files}, batch_size=0)
    with pytest.raises(EvdepthInputError, match="exactly one"):
        EventDataModule()
    dm = EventDataModule({"train": files}, slice_len=10, batch_size=8, num_workers=0)
    with pytest.raises(EvdepthInputError, match=r"'batch_size'.*at most the 7 training slices"):
        dm.train_dataloader()
    with pytest.raises(EvdepthInputError, match=r"'bins'.*at least slice_len=40"):
        ClipDataset(files, slice_len=40)
    with pytest.raises(EvdepthInputError, match=r"'gt_fields'.*among"):
        EventDataModule({"train": files}, train_gt=["disparity"])
    with pytest.raises(EvdepthInputError, match=r"'gt_fields'.*both or neither"):
        EventDataModule({"train": files}, train_gt=["flow"])
    assert ClipDataset(files, 10, gt_fields=["flow"])[0].flow_bwd is None


def test_datamodule_from_dataset_config(tmp_path, monkeypatch):
    from test_data_cache import config, toy_generator

    monkeypatch.setitem(generated.GENERATORS, "synthetic", toy_generator)
    cfg = config(splits={"train": 2, "val": 1, "test": 1}, sequence_duration=0.2)
    dm = EventDataModule(
        dataset=cfg,
        cache_root=tmp_path,
        slice_len=10,
        window=10,
        batch_size=2,
        num_workers=0,
        generate_workers=0,
    )
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch.frames.shape == (2, 10, 2, 8, 10) and batch.depth is None
    assert len(dm.datasets["val"]) == 2 and dm.min_events == 10
    dm.setup("test")
    assert next(iter(dm.test_dataloader())).frames.shape == (2, 10, 2, 8, 10)


def test_datamodule_on_the_simulator(tmp_path):
    """End to end on real simulated data (32x40, 0.2 s): generation, cache, slices, GT, batches."""
    from omegaconf import OmegaConf

    from evdepth.conf import dataset_config

    cfg = OmegaConf.merge(
        dataset_config("synthetic"),
        {
            "height": 32,
            "width": 40,
            "sequence_duration": 0.2,
            "bin_duration": 0.01,
            "splits": {"train": 2, "val": 1, "test": 0},
        },
    )
    dm = EventDataModule(
        dataset=cfg,
        cache_root=tmp_path,
        slice_len=10,
        window=5,
        batch_size=2,
        num_workers=0,
        generate_workers=0,
        augment=False,
    )
    dm.prepare_data()
    dm.setup("fit")
    assert len(dm.datasets["train"]) == 4 and len(dm.datasets["val"]) == 2
    batch = next(iter(dm.val_dataloader()))  # deterministic: bins 0..9 and 10..19 of the val sequence
    assert batch.frames.shape == (2, 10, 2, 32, 40) and batch.flow.shape == (2, 10, 2, 32, 40)
    assert torch.all(batch.depth >= 0) and torch.any(batch.depth > 0)
    torch.testing.assert_close(batch.t_edges[1, 0], batch.t_edges[0, -1])  # consecutive slices
    kept = sum(len(w) for w in batch.windows)
    assert kept == int(batch.frames.sum())  # every counted event is in the flat event batches, once
