"""The dataset cache: keys, seeds, reuse, resume, process pool and config validation."""

from __future__ import annotations

import json
import logging
import os

import numpy as np
import pytest

from evdepth.data.cache import ensure_dataset, validate_dataset_config
from evdepth.data.format import SequenceFile
from evdepth.data.generated import dataset_key, sequence_seed
from evdepth.data.store import load_dataset, source_digest
from evdepth.errors import EvdepthInputError
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events


def toy_generator(cfg: dict, seed: int) -> Sequence:
    """A module-level (picklable) stand-in for the simulator: random events from ``seed``."""
    rng = np.random.default_rng(seed)
    n = 200
    t = np.sort(rng.uniform(0.0, cfg["sequence_duration"], n))
    ev = Events(t, rng.uniform(0, cfg["width"], n), rng.uniform(0, cfg["height"], n), rng.choice([-1, 1], n))
    bins = bin_events(t, cfg["bin_duration"], cfg["bin_cap"], t_start=0.0, t_end=cfg["sequence_duration"])
    return Sequence(ev, bins, np.eye(3), cfg["height"], cfg["width"], attrs={"toy_seed": seed})


def failing_generator(cfg: dict, seed: int) -> Sequence:
    """Picklable generator that fails on train sequence 1 of dataset seed 7."""
    if seed == sequence_seed(7, "train", 1):
        raise EvdepthInputError("toy: field 'sim': expected a working simulator, found a broken one")
    return toy_generator(cfg, seed)


def config(**changes) -> dict:
    cfg = {
        "kind": "synthetic",
        "name": "toy",
        "height": 8,
        "width": 10,
        "bin_duration": 0.01,
        "bin_cap": None,
        "min_events_per_bin": 10,
        "sequence_duration": 0.1,
        "splits": {"train": 3, "val": 1, "test": 1},
        "seed": 7,
        "sim": {"scene": "room_noise"},
    }
    cfg.update(changes)
    return cfg


class Recorder:
    """An in-process generator that records the seeds it was called with (and can fail on one)."""

    def __init__(self, fail_at: int | None = None) -> None:
        self.seeds: list[int] = []
        self.fail_at = fail_at

    def __call__(self, cfg: dict, seed: int) -> Sequence:
        if len(self.seeds) == self.fail_at:
            raise KeyboardInterrupt
        self.seeds.append(seed)
        return toy_generator(cfg, seed)


def test_key_covers_generation_not_usage():
    base = dataset_key(validate_dataset_config(config()))
    assert len(base) == 12 and base == dataset_key(validate_dataset_config(config()))
    assert dataset_key(config(splits={"train": 9, "val": 0, "test": 0}, min_events_per_bin=3)) == base
    assert dataset_key(config(sim={"scene": "room_checker"})) != base
    assert dataset_key(config(bin_duration=0.02)) != base
    assert dataset_key(config(seed=8)) != base


def test_key_follows_the_generator_code(monkeypatch):
    from evdepth.data import generated

    base = dataset_key(config())
    monkeypatch.setattr(generated, "source_digest", lambda package: "edited simulator")
    assert dataset_key(config()) != base


def test_key_follows_the_renderer():
    def key(renderer: str) -> str:
        return dataset_key(config(sim={"scene": "room_noise", "renderer": renderer}))

    assert key("compiled") != key("numpy")


def test_seeds_are_deterministic_and_distinct():
    seeds = {sequence_seed(7, s, i) for s in ("train", "val", "test") for i in range(50)}
    assert len(seeds) == 150
    assert sequence_seed(7, "train", 3) == sequence_seed(7, "train", 3) != sequence_seed(8, "train", 3)
    ss = np.random.SeedSequence(entropy=7, spawn_key=(1, 4))  # independent reference: split code 1 = val
    assert sequence_seed(7, "val", 4) == int(ss.generate_state(1, dtype=np.uint64)[0]) >> 1


def test_generate_then_reuse(tmp_path):
    gen = Recorder()
    cached = ensure_dataset(config(), tmp_path, num_workers=0, generator=gen, progress=False)
    assert cached.root == tmp_path / f"toy-{cached.key}" and cached.generated == 5
    assert [len(cached.files[s]) for s in ("train", "val", "test")] == [3, 1, 1]
    assert [p.name for p in cached.files["train"]] == ["seq_0000.h5", "seq_0001.h5", "seq_0002.h5"]
    assert gen.seeds == [
        sequence_seed(7, s, i) for s, n in (("train", 3), ("val", 1), ("test", 1)) for i in range(n)
    ]
    manifest = json.loads((cached.root / "manifest.json").read_text())
    assert manifest["key"] == cached.key and manifest["config"]["name"] == "toy"
    assert manifest["splits"]["train"][1]["seed"] == sequence_seed(7, "train", 1)
    with SequenceFile(cached.files["val"][0]) as f:
        assert f.attrs["toy_seed"] == sequence_seed(7, "val", 0)
        assert f.attrs["dataset"]["split"] == "val" and f.attrs["dataset"]["key"] == cached.key
    mtimes = [p.stat().st_mtime_ns for s in cached.files.values() for p in s]

    never = Recorder(fail_at=0)  # raises if called: a reused cache must not generate
    again = ensure_dataset(config(), tmp_path, num_workers=0, generator=never, progress=False)
    assert again.generated == 0 and again.files == cached.files
    assert [p.stat().st_mtime_ns for s in again.files.values() for p in s] == mtimes
    assert load_dataset(cached.root).files == cached.files

    fewer = ensure_dataset(
        config(splits={"train": 2}), tmp_path, num_workers=0, generator=never, progress=False
    )
    assert fewer.files["train"] == cached.files["train"][:2] and fewer.files["val"] == []


def test_the_next_run_removes_the_temp_files_of_killed_writers_and_says_so(tmp_path, killed_writer, caplog):
    cached = ensure_dataset(config(), tmp_path, num_workers=0, generator=toy_generator, progress=False)
    orphan = killed_writer(cached.root / "train" / "seq_0003.h5")
    # The temporary file of a writer still running (another job on the same cache) is left alone.
    live = cached.root / "train" / f".seq_0004.h5.{os.getppid()}.0123456789ab.tmp"
    live.write_bytes(b"being written")
    with caplog.at_level(logging.WARNING, logger="evdepth.data.store"):
        again = ensure_dataset(config(), tmp_path, num_workers=0, generator=toy_generator, progress=False)
    assert again.generated == 0 and not orphan.exists() and live.exists()
    assert f"{cached.root}: removed 1 temporary file(s) of killed writers (0.0 MB)" in caplog.text
    assert orphan.name in caplog.text


def test_resume_and_grow_generate_only_what_is_missing(tmp_path):
    cached = ensure_dataset(config(), tmp_path, num_workers=0, generator=Recorder(), progress=False)
    (cached.root / "manifest.json").unlink()
    cached.files["train"][1].unlink()
    gen = Recorder()
    resumed = ensure_dataset(config(), tmp_path, num_workers=0, generator=gen, progress=False)
    assert gen.seeds == [sequence_seed(7, "train", 1)] and resumed.generated == 1

    gen = Recorder()
    grown = ensure_dataset(
        config(splits={"train": 5, "val": 1, "test": 1}),
        tmp_path,
        num_workers=0,
        generator=gen,
        progress=False,
    )
    assert gen.seeds == [sequence_seed(7, "train", 3), sequence_seed(7, "train", 4)]
    assert grown.root == cached.root and len(grown.files["train"]) == 5


def test_interrupted_generation_keeps_finished_sequences(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        ensure_dataset(config(), tmp_path, num_workers=0, generator=Recorder(fail_at=2), progress=False)
    (root,) = tmp_path.iterdir()
    assert not (root / "manifest.json").exists()
    assert sorted(p.name for p in (root / "train").iterdir()) == ["seq_0000.h5", "seq_0001.h5"]
    gen = Recorder()
    done = ensure_dataset(config(), tmp_path, num_workers=0, generator=gen, progress=False)
    assert done.generated == 3 and gen.seeds[0] == sequence_seed(7, "train", 2)


def test_process_pool_matches_in_process_generation(tmp_path):
    cfg = config(splits={"train": 3})
    pooled = ensure_dataset(cfg, tmp_path / "a", num_workers=2, generator=toy_generator, progress=False)
    serial = ensure_dataset(cfg, tmp_path / "b", num_workers=0, generator=toy_generator, progress=False)
    assert pooled.generated == serial.generated == 3
    for a, b in zip(pooled.files["train"], serial.files["train"], strict=True):
        ea, eb = SequenceFile(a).read_sequence().events, SequenceFile(b).read_sequence().events
        assert np.array_equal(ea.t, eb.t) and np.array_equal(ea.x, eb.x)


def _generate_in_a_loky_job(root: str) -> int:
    cfg = config(splits={"train": 2, "val": 0, "test": 0})
    generated = ensure_dataset(cfg, root, num_workers=2, generator=toy_generator, progress=False).generated
    # The datamodule's loaders ask for the same kind of context (DataLoader workers under loky used to fail
    # with a pickling error).
    from torch.utils.data import DataLoader

    from evdepth.data.processes import worker_context

    loader = DataLoader(list(range(4)), batch_size=2, num_workers=1, multiprocessing_context=worker_context())
    assert [b.tolist() for b in loader] == [[0, 1], [2, 3]]
    return generated


@pytest.mark.slow
def test_process_pool_works_inside_a_joblib_loky_job(tmp_path):
    # What a Hydra multirun with the joblib launcher does when the dataset is not cached yet: a pool of
    # spawned generator processes inside a loky worker (it used to hang, re-spawning failing children).
    joblib = pytest.importorskip("joblib")
    with joblib.parallel_config(backend="loky", n_jobs=2):
        counts = joblib.Parallel(timeout=240)(
            joblib.delayed(_generate_in_a_loky_job)(str(tmp_path / name)) for name in ("a", "b")
        )
    assert counts == [2, 2]


def test_worker_error_stops_the_pool_cleanly(tmp_path):
    with pytest.raises(EvdepthInputError, match="broken one"):
        ensure_dataset(config(), tmp_path, num_workers=2, generator=failing_generator, progress=False)
    (root,) = tmp_path.iterdir()
    assert not (root / "manifest.json").exists()
    assert not [p for p in root.rglob("*") if p.suffix == ".tmp"]
    assert not (root / "train" / "seq_0001.h5").exists()


@pytest.mark.parametrize(
    ("changes", "key", "expected"),
    [
        ({"bin_duration": -0.01}, "dataset.bin_duration", "positive"),
        ({"bin_duration": "10ms"}, "dataset.bin_duration", "positive"),
        ({"sequence_duration": 0}, "dataset.sequence_duration", "positive"),
        ({"kind": "mystery"}, "dataset.kind", "known dataset kinds"),
        ({"name": "a/b"}, "dataset.name", "folder-safe"),
        ({"height": 0}, "dataset.height", ">= 1"),
        ({"width": 12.5}, "dataset.width", "integer"),
        ({"bin_cap": 0}, "dataset.bin_cap", ">= 1"),
        ({"min_events_per_bin": -1}, "dataset.min_events_per_bin", ">= 0"),
        ({"seed": -3}, "dataset.seed", ">= 0"),
        ({"splits": {"train": -1}}, "dataset.splits", ">= 0"),
        ({"splits": {"training": 2}}, "dataset.splits", "keys among"),
        ({"splits": {"train": 0, "val": 0, "test": 0}}, "dataset.splits", "at least one sequence"),
    ],
)
def test_invalid_config_values(tmp_path, changes, key, expected):
    with pytest.raises(EvdepthInputError, match=expected) as err:
        ensure_dataset(config(**changes), tmp_path, num_workers=0, generator=toy_generator, progress=False)
    assert str(err.value).startswith(key)
    assert list(tmp_path.iterdir()) == []


def test_invalid_sim_field_is_reported(tmp_path):
    pytest.importorskip("evdepth.sim.world")
    with pytest.raises(EvdepthInputError, match=r"dataset\.sim.*warp_speed"):
        ensure_dataset(config(sim={"warp_speed": 9}), tmp_path, num_workers=0, progress=False)


def test_a_truncated_or_broken_cache_file_is_regenerated(tmp_path):
    first = ensure_dataset(config(), tmp_path, num_workers=0, generator=toy_generator, progress=False)
    victim = first.files["train"][1]
    intact = victim.read_bytes()
    victim.write_bytes(intact[: len(intact) // 2])  # truncated, e.g. by a full disk or a killed copy
    again = ensure_dataset(config(), tmp_path, num_workers=0, generator=toy_generator, progress=False)
    assert again.generated == 1 and victim.read_bytes() == intact  # regenerated, identical (same seed)
    with SequenceFile(victim) as f:
        assert f.n_bins == 10
    # A manifest of an older evdepth (no sizes): every file gets the index check; a broken one is regenerated.
    manifest = json.loads((first.root / "manifest.json").read_text())
    for entries in manifest["splits"].values():
        for entry in entries:
            del entry["size"]
    (first.root / "manifest.json").write_text(json.dumps(manifest))
    broken = first.files["test"][0]
    broken.write_bytes(b"\0" * broken.stat().st_size)
    fixed = ensure_dataset(config(), tmp_path, num_workers=0, generator=toy_generator, progress=False)
    assert fixed.generated == 1
    with SequenceFile(broken) as f:
        assert f.n_bins == 10
    sizes = [e["size"] for entries in fixed.manifest["splits"].values() for e in entries]
    assert len(sizes) == 5 and all(size > 0 for size in sizes)


def test_an_unusable_cache_root_is_one_clear_error_before_generating(tmp_path):
    (tmp_path / "a_file").write_text("")
    with pytest.raises(EvdepthInputError, match=r"cache_root: field 'cache_root'.*a_file"):
        ensure_dataset(config(), tmp_path / "a_file" / "cache", num_workers=2, generator=toy_generator)


def test_split_is_empty_reads_every_kind_of_split_declaration() -> None:
    from evdepth.data.cache import split_is_empty

    assert split_is_empty({"splits": {"train": 2, "val": 0}}, "val")
    assert split_is_empty({"splits": {"train": 2}}, "test")
    assert not split_is_empty({"splits": {"train": 2, "val": 1}}, "val")
    assert split_is_empty({"sequences": {"train": ["a"], "val": []}}, "val")
    assert not split_is_empty({"sequences": {"train": ["a"], "val": ["b"]}}, "val")
    assert split_is_empty({"split": "train", "path": "rec.aedat4"}, "val")
    assert not split_is_empty({"split": "val", "path": "rec.aedat4"}, "val")


def test_source_digest_follows_python_and_cpp_sources(tmp_path, monkeypatch):
    """An edit of a generator's C++ (the compiled renderer) changes its digest, as one of its Python does."""
    package = tmp_path / "fake_generator"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "render.cpp").write_text("int a;\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    first = source_digest("fake_generator")
    (package / "render.cpp").write_text("int b;\n")
    second = source_digest("fake_generator")
    (package / "__init__.py").write_text("x = 1\n")
    assert len({first, second, source_digest("fake_generator")}) == 3
