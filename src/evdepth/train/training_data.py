"""The training data as the schedules read it: a resumable offline order, and data errors that name the file.

Offline order (docs/design.md §7.4). Epoch e visits the training slices in a permutation seeded by
(seed, e) (:class:`EpochOrder`), and item k of that permutation is read with the
:class:`~evdepth.data.datamodule.ClipDataset`'s generator reseeded by (seed, e, k) (:class:`SeededItems`): its
random start bin and its augmentation depend on nothing else — not on the worker process that reads it, not
on what was read before it. Where the stage is — the epoch and the batches of it done — is the state of the
:class:`DataPosition` callback, saved in every checkpoint; a resumed run skips the batches done and reads
exactly the batches the uninterrupted run reads next, mid-epoch included.

Data errors. Training reads a generated dataset with the index check only (its writer checked the events);
a bad event found while a slice is read is named by the clip reader by its bin in the slice only, so
:class:`SeededItems` names the file and the absolute event index (:func:`locate_data_error`). The online
stream checks its files in full when it opens them, which names both already.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import lightning as L
import numpy as np
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from evdepth.data.datamodule import ClipDataset, EventDataModule
from evdepth.data.format import SequenceFile
from evdepth.errors import EvdepthInputError
from evdepth.events.clip import Clip

#: What :class:`EpochOrder` yields and :class:`SeededItems` reads: (epoch, position in the epoch's
#: permutation, index of the slice in the dataset).
ItemKey = tuple[int, int, int]


def locate_data_error(path: Path, start: int, stop: int, error: EvdepthInputError) -> EvdepthInputError:
    """``error``, raised while reading bins ``[start, stop)`` of the sequence file ``path``, as an error that
    names the file and — for bad event content — the absolute index of the first bad event: the file's full
    check (:class:`~evdepth.data.format.SequenceFile` with ``check="full"``, which training skips for a
    generated dataset) runs on this error path only."""
    try:
        SequenceFile(path, check="full").close()
    except EvdepthInputError as located:
        return located
    return EvdepthInputError(f"{path}: bins [{start}, {stop}): {error}")


class DataPosition(L.Callback):
    """Where the offline stage is in its data: the epoch and how many of its batches are done.

    Its state (saved in every checkpoint) is restored before the training loader is made, and the first epoch
    :class:`EpochOrder` reads after a resume starts after the batches done (:meth:`skip`).
    """

    def __init__(self) -> None:
        self.epoch = 0
        self.batches_done = 0
        self._resume: tuple[int, int] | None = None

    def on_train_batch_start(
        self, trainer: L.Trainer, module: L.LightningModule, batch, batch_idx: int
    ) -> None:
        # Counted at the start of the batch: a checkpoint written when it ends (any callback order) holds it.
        self.epoch, self.batches_done = trainer.current_epoch, batch_idx + 1

    def state_dict(self) -> dict[str, int]:
        return {"epoch": self.epoch, "batches_done": self.batches_done}

    def load_state_dict(self, state_dict: dict[str, int]) -> None:
        self._resume = (int(state_dict["epoch"]), int(state_dict["batches_done"]))

    def skip(self, epoch: int) -> int:
        """Batches of ``epoch`` done before the resume (0 for any other epoch); asked once, at the first epoch
        read after the resume."""
        resume, self._resume = self._resume, None
        return resume[1] if resume is not None and resume[0] == epoch else 0


class EpochOrder(DistributedSampler):
    """The order of the training slices: epoch e is the permutation of ``np.random.default_rng([seed, e])``.

    Rank r of R = ``num_replicas`` reads positions r, r + R, ... (``drop_last``: every rank the same count,
    the tail of the permutation unread). Yields :data:`ItemKey` values, skipping the batches ``position``
    says were done. A :class:`DistributedSampler`, so that Lightning keeps it under DDP.

    Args:
        size: slices in the dataset.
        seed: the job's seed.
        batch_size: B, slices per batch (the unit of :meth:`DataPosition.skip`).
        position: the stage's data position.
        num_replicas, rank: the data-parallel layout.
    """

    def __init__(
        self,
        size: int,
        seed: int,
        batch_size: int,
        position: DataPosition,
        num_replicas: int = 1,
        rank: int = 0,
    ) -> None:
        super().__init__(
            range(size), num_replicas=num_replicas, rank=rank, shuffle=True, seed=seed, drop_last=True
        )
        self.batch_size = batch_size
        self.position = position

    def __iter__(self) -> Iterator[ItemKey]:
        order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self.dataset))
        positions = range(self.rank, self.num_samples * self.num_replicas, self.num_replicas)
        skipped = self.position.skip(self.epoch) * self.batch_size
        for p in positions[skipped:]:
            yield self.epoch, p, int(order[p])

    def __len__(self) -> int:
        return self.num_samples


class SeededItems(Dataset):
    """The slices of a :class:`ClipDataset` read by :data:`ItemKey`: its generator reseeded by
    (dataset seed, epoch, position) first, so that the random start bin and the augmentation of an item depend
    on its key only. Data errors name the file and, for bad events, the event (:func:`locate_data_error`)."""

    def __init__(self, clips: ClipDataset) -> None:
        self.clips = clips

    def __len__(self) -> int:
        return len(self.clips)

    def _reseed(self, epoch: int, position: int) -> None:
        seeded = np.random.default_rng([self.clips.seed, epoch, position])
        self.clips.rng().bit_generator.state = seeded.bit_generator.state

    def __getitem__(self, key: ItemKey) -> Clip:
        epoch, position, index = key
        self._reseed(epoch, position)
        try:
            return self.clips[index]
        except EvdepthInputError as e:
            self._reseed(epoch, position)  # the same start bin as the failed read
            f, start = self.clips.slice_start(index)
            raise locate_data_error(self.clips.files[f].path, start, start + self.clips.slice_len, e) from e


class OrderedDataModule(EventDataModule):
    """:class:`EventDataModule` whose training loader reads in the resumable order (module docstring).

    Args:
        position: the stage's :class:`DataPosition` (also one of the trainer's callbacks).
        **kwargs: as :class:`EventDataModule`.
    """

    def __init__(self, position: DataPosition, **kwargs) -> None:
        super().__init__(**kwargs)
        self.position = position

    def train_dataloader(self) -> DataLoader:
        plain = super().train_dataloader()  # its checks, batch size and workers; only the order differs
        world, rank = (1, 0) if self.trainer is None else (self.trainer.world_size, self.trainer.global_rank)
        order = EpochOrder(len(plain.dataset), self.seed, plain.batch_size, self.position, world, rank)
        return DataLoader(
            SeededItems(plain.dataset),
            batch_size=plain.batch_size,
            sampler=order,
            drop_last=plain.drop_last,
            num_workers=plain.num_workers,
            persistent_workers=plain.persistent_workers,
            multiprocessing_context=plain.multiprocessing_context,
            collate_fn=plain.collate_fn,
        )
