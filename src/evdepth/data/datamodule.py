"""Training data: slices of L bins of sequence files, collated into lockstep batches of B slices.

A training *slice* is L consecutive bins of one sequence (a :class:`~evdepth.events.clip.Clip`). A
batch stacks B slices of equal L; the training loop steps through their bins together (lockstep),
one loss window of ``window`` (T) bins at a time, so ``L`` must be a multiple of T. The hidden state
of the recurrent network is reset between batches (docs/design.md §6, §7).

- Training slices start at a uniformly random bin (each draw from a per-worker generator) and are
  augmented (docs/design.md §2); an epoch holds ``sum(n_bins // L)`` slices over the split's files.
- Validation / test slices are deterministic and non-overlapping: bins ``[k L, (k + 1) L)`` of every
  file; the last ``n_bins % L`` bins of each file are not part of any evaluation slice.

HDF5 access is worker safe: every :class:`~evdepth.data.format.SequenceFile` is validated once in
the main process and closed; each DataLoader worker opens its own handles on first read.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, get_worker_info

from evdepth.checks import check_int
from evdepth.data.cache import ensure_dataset, validate_dataset_config
from evdepth.data.clips import read_clip
from evdepth.data.format import SequenceFile
from evdepth.data.processes import worker_context
from evdepth.data.store import default_cache_root, plain_config
from evdepth.errors import input_error
from evdepth.events.augment import AugmentConfig, augment
from evdepth.events.batch import EventBatch, collate_events
from evdepth.events.bin_time import MIN_EVENTS_PER_BIN
from evdepth.events.clip import CLIP_EXTRA_FIELDS, Clip
from evdepth.events.sequence import CLIP_GT_FIELDS, ClipGroundTruth


def check_gt_fields(
    source: str, fields: Sequence[str] | None, augment_cfg: AugmentConfig | None
) -> tuple[str, ...]:
    """Validate a selection of GT fields (None = all of ``CLIP_GT_FIELDS``)."""
    fields = CLIP_GT_FIELDS if fields is None else tuple(fields)
    unknown = sorted(set(fields) - set(CLIP_GT_FIELDS))
    if unknown:
        raise input_error(source, "gt_fields", f"fields among {list(CLIP_GT_FIELDS)}", unknown)
    if (
        augment_cfg is not None
        and augment_cfg.time_reversal > 0
        and ("flow" in fields) != ("flow_bwd" in fields)
    ):
        raise input_error(
            source,
            "gt_fields",
            "both or neither of flow and flow_bwd when time reversal "
            "augmentation is on (reversing GT flow swaps them)",
            list(fields),
        )
    return fields


def check_slicing(slice_len: object, window: object, source: str = "data") -> tuple[int, int]:
    """Validate the slice length L and loss window T: positive integers with L a multiple of T."""
    slice_len = check_int(source, "slice_len", slice_len, low=1)
    window = check_int(source, "window", window, low=1)
    if slice_len % window:
        raise input_error(source, "slice_len", f"a multiple of window={window} (bins)", slice_len)
    return slice_len, window


@dataclass
class ClipBatch(ClipGroundTruth):
    """B slices of L bins, stacked for lockstep training (B = batch, L = slice length, T = window).

    - ``frames`` (B, L, 2, H, W) float32: count frames (negative, positive);
    - ``K`` (B, 3, 3) float32: intrinsics (per slice: augmentation can mirror cx);
    - ``windows``: L / T :class:`EventBatch` values; ``windows[w]`` holds bins ``w T .. (w + 1) T - 1``
      of every slice (its ``bin`` index is relative to the window, ``batch`` is the slice index b);
    - the GT fields of :class:`~evdepth.events.sequence.ClipGroundTruth` as tensors with a leading batch
      axis, e.g. ``depth`` (B, L + 1, H, W) float32 [m, 0 = invalid], ``rel_pose`` (B, L, 6) float32,
      ``flow`` / ``flow_bwd`` (B, L, 2, H, W) float32 [px/bin]: GT when every slice has it, else None;
    - ``t_edges`` (B, L + 1) float64 [s]: bin edge times (None if the clips carry none).
    """

    frames: torch.Tensor
    K: torch.Tensor
    windows: list[EventBatch]
    window: int
    t_edges: torch.Tensor | None = None

    @property
    def batch_size(self) -> int:
        return int(self.frames.shape[0])

    @property
    def slice_len(self) -> int:
        return int(self.frames.shape[1])

    def to(self, device: torch.device | str) -> ClipBatch:
        """A copy with every tensor on ``device`` (used by Lightning's batch transfer)."""
        moved = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in moved.items():
            if isinstance(value, torch.Tensor):
                moved[name] = value.to(device)
        moved["windows"] = [w.to(device) for w in self.windows]
        return ClipBatch(**moved)


def collate_clips(clips: Sequence[Clip], window: int, min_events: int = MIN_EVENTS_PER_BIN) -> ClipBatch:
    """Stack B clips of equal length L into a :class:`ClipBatch` (``L % window == 0`` required).

    Args:
        clips: B clips of the same L, height and width.
        window: T, bins per loss window.
        min_events: empty-bin threshold for :func:`collate_events`.
    """
    clips = list(clips)
    if not clips:
        raise input_error("collate_clips", "clips", "at least one clip", "none")
    first = clips[0]
    check_slicing(first.n_bins, window, "collate_clips")
    for b, c in enumerate(clips):
        if (c.n_bins, c.height, c.width) != (first.n_bins, first.height, first.width):
            raise input_error(
                "collate_clips",
                f"clips[{b}]",
                f"L={first.n_bins} bins of {first.height}x{first.width} like clips[0]",
                f"L={c.n_bins} bins of {c.height}x{c.width}",
            )
    out = {
        "frames": torch.from_numpy(np.stack([c.frames for c in clips])),
        "K": torch.from_numpy(np.stack([c.K for c in clips]).astype(np.float32)),
    }
    for name in CLIP_EXTRA_FIELDS:
        present = [getattr(c, name) is not None for c in clips]
        if any(present) and not all(present):
            b = present.index(False)
            raise input_error("collate_clips", f"clips[{b}].{name}", f"{name} like the other clips", "None")
        if all(present):
            out[name] = torch.from_numpy(np.stack([getattr(c, name) for c in clips]))
    n_windows = first.n_bins // window
    out["windows"] = [
        collate_events([c.events[w * window : (w + 1) * window] for c in clips], min_events=min_events)
        for w in range(n_windows)
    ]
    return ClipBatch(window=window, **out)


class ClipDataset(Dataset):
    """Slices of ``slice_len`` bins of a list of sequence files, as :class:`Clip` values.

    Args:
        files: sequence files (:mod:`evdepth.data.format`); each needs at least ``slice_len`` bins.
        slice_len: L, bins per slice.
        random_slices: True: uniformly random start bins (training); False: deterministic,
            non-overlapping slices ``[k L, (k + 1) L)`` (evaluation).
        augment_cfg: augmentation probabilities (None: no augmentation).
        min_events: empty-bin threshold for the count frames.
        seed: base seed of the per-worker random generators (start bins and augmentation).
        check: validation of the files at construction (see :class:`SequenceFile`).
        gt_fields: GT to load, among ``CLIP_GT_FIELDS`` (default all); a file without one of them
            simply yields clips without it. GT flows are the bulk of the data: load them only if used.
    """

    def __init__(
        self,
        files: Sequence[str | os.PathLike],
        slice_len: int,
        random_slices: bool = False,
        augment_cfg: AugmentConfig | None = None,
        min_events: int = MIN_EVENTS_PER_BIN,
        seed: int = 0,
        check: str = "full",
        gt_fields: Sequence[str] | None = None,
    ) -> None:
        self.slice_len = check_int("ClipDataset", "slice_len", slice_len, low=1)
        self.gt_fields = check_gt_fields("ClipDataset", gt_fields, augment_cfg)
        self.min_events = check_int("ClipDataset", "min_events", min_events, low=0)
        self.random_slices = bool(random_slices)
        self.augment_cfg = augment_cfg
        self.seed = int(seed)
        self.files: list[SequenceFile] = []
        self.items: list[tuple[int, int]] = []  # (file index, slice index within the file)
        for path in files:
            sf = SequenceFile(path, check=check)
            sf.close()  # validated here; each worker process opens its own handle on first read
            if sf.n_bins < self.slice_len:
                raise input_error(str(path), "bins", f"at least slice_len={self.slice_len} bins", sf.n_bins)
            self.items += [(len(self.files), k) for k in range(sf.n_bins // self.slice_len)]
            self.files.append(sf)
        self._rng: np.random.Generator | None = None
        self._rng_key: tuple | None = None

    def __len__(self) -> int:
        return len(self.items)

    def rng(self) -> np.random.Generator:
        """This process's generator: seeded by (seed, DataLoader worker seed), created on first use.

        The worker seed changes with every DataLoader iterator (and follows ``torch.manual_seed``), so
        workers draw different slices from each other and from epoch to epoch, reproducibly.
        """
        info = get_worker_info()
        key = (os.getpid(), None if info is None else info.seed)
        if self._rng is None or key != self._rng_key:
            entropy = [self.seed] if info is None else [self.seed, int(info.seed)]
            self._rng, self._rng_key = np.random.default_rng(entropy), key
        return self._rng

    def slice_start(self, index: int) -> tuple[int, int]:
        """(file index, start bin) of item ``index`` (a random start bin in training mode)."""
        f, k = self.items[index]
        if self.random_slices:
            return f, int(self.rng().integers(0, self.files[f].n_bins - self.slice_len + 1))
        return f, k * self.slice_len

    def __getitem__(self, index: int) -> Clip:
        f, start = self.slice_start(index)
        clip = read_clip(
            self.files[f], start, start + self.slice_len, gt_fields=self.gt_fields, min_events=self.min_events
        )
        if self.augment_cfg is not None:
            clip = augment(clip, self.augment_cfg, self.rng())
        return clip


def _augment_config(value: AugmentConfig | Mapping | bool | None) -> AugmentConfig | None:
    if value is None or value is False:
        return None
    if value is True:
        return AugmentConfig()
    if isinstance(value, AugmentConfig):
        return value
    if isinstance(value, Mapping):
        try:
            return AugmentConfig(**plain_config(value))
        except TypeError as e:
            raise input_error("data.augment", "augment", "fields of AugmentConfig", e) from e
    raise input_error("data.augment", "augment", "an AugmentConfig, a mapping, true/false or null", value)


class EventDataModule(L.LightningDataModule):
    """Train / val / test loaders of lockstep :class:`ClipBatch` values over sequence files.

    Give either ``files_by_split`` ({"train": [...], "val": [...], "test": [...]}, missing splits are
    empty) or ``dataset`` (a dataset config, generated and cached by :func:`ensure_dataset` in
    ``prepare_data``).

    Args:
        files_by_split: sequence files of each split.
        dataset: dataset config (the ``dataset`` Hydra group).
        cache_root: dataset cache folder (default ``$EVDEPTH_DATA_DIR`` or ``data_cache``).
        slice_len: L, bins per slice (default 100, docs/design.md §7).
        window: T, bins per loss window (default 10); ``slice_len`` must be a multiple of it.
        batch_size: B, slices per training batch (training drops the last incomplete batch).
        eval_batch_size: slices per validation / test batch (default ``batch_size``).
        num_workers: DataLoader worker processes.
        augment: augmentation of training slices: an AugmentConfig / mapping of its fields, True
            (defaults, p = 0.5 each) or None / False (off).
        min_events: empty-bin threshold (default: the dataset's ``min_events_per_bin``, else 10).
        seed: base seed of the slice and augmentation draws.
        generate_workers: processes generating a dataset that is not cached yet.
        check: file validation at setup (``"full"`` or ``"index"``, see :class:`SequenceFile`); default
            ``"index"`` for a generated dataset (its writer ran the full checks), else ``"full"``.
        train_gt: GT loaded with training slices (default depth and relative pose: small, enough for
            monitoring; the self-supervised loss needs none).
        eval_gt: GT loaded with validation / test slices (default: all, flows included).
    """

    def __init__(
        self,
        files_by_split: Mapping[str, Sequence[str | os.PathLike]] | None = None,
        dataset: Mapping | None = None,
        cache_root: str | os.PathLike | None = None,
        slice_len: int = 100,
        window: int = 10,
        batch_size: int = 8,
        eval_batch_size: int | None = None,
        num_workers: int = 2,
        augment: AugmentConfig | Mapping | bool | None = True,
        min_events: int | None = None,
        seed: int = 0,
        generate_workers: int = 2,
        check: str | None = None,
        train_gt: Sequence[str] = ("depth", "rel_pose"),
        eval_gt: Sequence[str] = CLIP_GT_FIELDS,
    ) -> None:
        super().__init__()
        if (files_by_split is None) == (dataset is None):
            raise input_error(
                "EventDataModule", "files_by_split/dataset", "exactly one of the two", "both or none"
            )
        self.slice_len, self.window = check_slicing(slice_len, window, "data")
        self.batch_size = check_int("data", "batch_size", batch_size, low=1)
        self.eval_batch_size = check_int(
            "data", "eval_batch_size", batch_size if eval_batch_size is None else eval_batch_size, low=1
        )
        self.num_workers = check_int("data", "num_workers", num_workers, low=0)
        self.generate_workers = check_int("data", "generate_workers", generate_workers, low=0)
        self.augment_cfg = _augment_config(augment)
        self.train_gt = check_gt_fields("data", train_gt, self.augment_cfg)
        self.eval_gt = check_gt_fields("data", eval_gt, None)
        self.dataset_cfg = None if dataset is None else validate_dataset_config(dataset)
        if min_events is None:
            dataset_cfg = self.dataset_cfg or {}
            min_events = dataset_cfg.get("min_events_per_bin", MIN_EVENTS_PER_BIN)
        self.min_events = check_int("data", "min_events", min_events, low=0)
        self.seed = int(seed)
        self.check = check or ("full" if dataset is None else "index")
        self.cache_root = cache_root if cache_root is not None else default_cache_root()
        self.files_by_split: dict[str, list] | None = None
        if files_by_split is not None:
            unknown = set(files_by_split) - {"train", "val", "test"}
            if unknown:
                raise input_error(
                    "EventDataModule", "files_by_split", "keys among train, val, test", sorted(unknown)
                )
            self.files_by_split = {s: list(files_by_split.get(s, [])) for s in ("train", "val", "test")}
        self.datasets: dict[str, ClipDataset] = {}

    def prepare_data(self) -> None:
        if self.dataset_cfg is not None:
            ensure_dataset(self.dataset_cfg, self.cache_root, num_workers=self.generate_workers)

    def setup(self, stage: str | None = None) -> None:
        if self.files_by_split is None:
            # Already generated by prepare_data (on rank 0): this only reads the manifest.
            cached = ensure_dataset(self.dataset_cfg, self.cache_root, num_workers=self.generate_workers)
            self.files_by_split = {s: list(cached.files.get(s, [])) for s in ("train", "val", "test")}
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",)}
        for split in wanted.get(stage, ("train", "val", "test")):
            if split not in self.datasets and self.files_by_split[split]:
                self.datasets[split] = ClipDataset(
                    self.files_by_split[split],
                    self.slice_len,
                    random_slices=split == "train",
                    augment_cfg=self.augment_cfg if split == "train" else None,
                    min_events=self.min_events,
                    seed=self.seed,
                    check=self.check,
                    gt_fields=self.train_gt if split == "train" else self.eval_gt,
                )

    def _loader(self, split: str, train: bool) -> DataLoader:
        if split not in self.datasets:
            self.setup(None)
        if split not in self.datasets:
            raise input_error("data", f"splits.{split}", "at least one sequence file", "none")
        ds = self.datasets[split]
        batch = self.batch_size if train else self.eval_batch_size
        if train and len(ds) < batch:
            expected = f"at most the {len(ds)} training slices of L={self.slice_len} bins"
            raise input_error("data", "batch_size", expected, batch)
        return DataLoader(
            ds,
            batch_size=batch,
            shuffle=train,
            drop_last=train,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            multiprocessing_context=worker_context() if self.num_workers > 0 else None,
            collate_fn=functools.partial(collate_clips, window=self.window, min_events=self.min_events),
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", train=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", train=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", train=False)
