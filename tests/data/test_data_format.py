"""The HDF5 sequence format: round trip, window access, atomic writes and validation of bad files."""

from __future__ import annotations

import os
import pickle

import h5py
import numpy as np
import pytest

from evdepth.atomic import atomic_path, remove_temp_files
from evdepth.data.format import FORMAT_VERSION, SequenceFile, write_sequence
from evdepth.errors import EvdepthInputError
from evdepth.events.sequence import Sequence
from evdepth.events.types import BinIndex, Events

GT = ("depth", "rel_pose", "cam_pose", "flow", "flow_bwd")


def test_round_trip_all_fields(tmp_path, make_sequence):
    seq = make_sequence()
    path = write_sequence(tmp_path / "s.h5", seq)
    with SequenceFile(path) as f:
        assert (f.n_bins, f.n_events, f.height, f.width) == (seq.n_bins, len(seq.events), 16, 20)
        assert f.attrs == seq.attrs
        assert set(f.gt_fields) == set(GT)
        back = f.read_sequence()
    for name in ("t", "x", "y", "p"):
        a, b = getattr(back.events, name), getattr(seq.events, name)
        assert a.dtype == b.dtype and np.array_equal(a, b)
    np.testing.assert_array_equal(back.bins.offsets, seq.bins.offsets)
    np.testing.assert_array_equal(back.bins.t_edges, seq.bins.t_edges)
    np.testing.assert_array_equal(back.K, seq.K)
    for name in GT:
        np.testing.assert_array_equal(getattr(back, name), getattr(seq, name))
    assert back.attrs == seq.attrs and (back.height, back.width) == (seq.height, seq.width)


@pytest.mark.parametrize("compression", [None, "lzf", "gzip"])
def test_window_reads_match_the_bin_index(tmp_path, make_sequence, compression):
    seq = make_sequence(n_bins=9, gt=True, seed=3)
    path = write_sequence(tmp_path / "s.h5", seq, compression=compression)
    f = SequenceFile(path)
    for start, stop in [(0, 9), (2, 5), (4, 4), (8, 9)]:
        bins = f.read_bins(start, stop)
        assert len(bins) == stop - start
        for k, ev in enumerate(bins):
            a, b = seq.bins.offsets[start + k], seq.bins.offsets[start + k + 1]
            np.testing.assert_array_equal(ev.t, seq.events.t[a:b])
            np.testing.assert_array_equal(ev.x, seq.events.x[a:b])
            np.testing.assert_array_equal(ev.p, seq.events.p[a:b])
        gt = f.read_gt(start, stop)
        np.testing.assert_array_equal(gt["depth"], seq.depth[start : stop + 1])
        np.testing.assert_array_equal(gt["cam_pose"], seq.cam_pose[start : stop + 1])
        np.testing.assert_array_equal(gt["rel_pose"], seq.rel_pose[start:stop])
        np.testing.assert_array_equal(gt["flow_bwd"], seq.flow_bwd[start:stop])
    with pytest.raises(EvdepthInputError, match="start <= stop"):
        f.read_bins(3, 10)
    f.close()


def test_without_gt_and_pickled_reader(tmp_path, make_sequence):
    seq = make_sequence(gt=False)
    path = write_sequence(tmp_path / "s.h5", seq)
    f = SequenceFile(path)
    assert f.gt_fields == () and f.read_gt(0, 3) == {}
    back = f.read_sequence()
    assert back.depth is None and back.flow is None
    clone = pickle.loads(pickle.dumps(f))  # what a spawned DataLoader worker gets: reopens lazily
    np.testing.assert_array_equal(clone.read_bins(1, 2)[0].t, f.read_bins(1, 2)[0].t)


def test_reader_reopens_after_fork(tmp_path, make_sequence):
    path = write_sequence(tmp_path / "s.h5", make_sequence())
    f = SequenceFile(path)
    expected = f.read_bins(2, 4)[1].x
    pid = os.fork()
    if pid == 0:  # child: must open its own handle (the inherited one is never used)
        ok = np.array_equal(f.read_bins(2, 4)[1].x, expected) and f._file is not None
        os._exit(0 if ok else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    np.testing.assert_array_equal(f.read_bins(2, 4)[1].x, expected)  # parent handle still fine


def test_atomic_write_leaves_nothing_on_interrupt(tmp_path, make_sequence, monkeypatch):
    target = tmp_path / "s.h5"
    write_sequence(target, make_sequence(seed=1))
    before = target.read_bytes()
    original = h5py.Group.create_dataset

    def interrupted(self, name, *args, **kwargs):
        if name == "K":
            raise KeyboardInterrupt
        return original(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_sequence(target, make_sequence(seed=2))
    with pytest.raises(KeyboardInterrupt):
        write_sequence(tmp_path / "new.h5", make_sequence(seed=2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]
    assert target.read_bytes() == before


def test_writer_rejects_bad_sequences_without_writing(tmp_path, make_sequence):
    seq = make_sequence()
    seq.events.x[5] = 20.0  # width is 20: outside the sensor
    with pytest.raises(EvdepthInputError, match=r"events/x.*\[0, 20\)"):
        write_sequence(tmp_path / "bad.h5", seq)
    empty = Sequence(Events.empty(), BinIndex([0, 0], [0.0, 0.01]), np.eye(3), 4, 4)
    with pytest.raises(EvdepthInputError, match="non-empty"):
        write_sequence(tmp_path / "empty.h5", empty)
    seq = make_sequence()
    seq.depth = seq.depth[:-1]
    with pytest.raises(EvdepthInputError, match="gt/depth.*shape"):
        write_sequence(tmp_path / "bad.h5", seq)
    seq = make_sequence()
    seq.attrs = {"not json": object()}
    with pytest.raises(EvdepthInputError, match="attrs"):
        write_sequence(tmp_path / "bad.h5", seq)
    assert list(tmp_path.iterdir()) == []


def _replace(f: h5py.File, name: str, data: np.ndarray) -> None:
    del f[name]
    f.create_dataset(name, data=data)


def _swap_times(f):
    t = f["events/t"][()]
    i = int(np.flatnonzero(np.diff(t) > 0)[3])
    t[i], t[i + 1] = t[i + 1], t[i]
    f["events/t"][...] = t


def _event_outside_its_bin(f):
    edges = f["bins/t_edges"][()]
    edges[3] = edges[4] - 1e-9  # bin 3 now starts after its own events
    f["bins/t_edges"][...] = edges


# (how the valid file is broken, field named in the error, text of the expectation)
BROKEN = {
    "missing group": (lambda f: f.__delitem__("bins"), "bins/offsets", "missing group"),
    "missing dataset": (lambda f: f.__delitem__("events/p"), "events/p", "missing dataset"),
    "missing calib": (lambda f: f.__delitem__("calib"), "calib/K", "missing group"),
    "missing attribute": (lambda f: f.attrs.__delitem__("height"), "attrs/height", "missing attribute"),
    "missing version": (lambda f: f.attrs.__delitem__("format_version"), "attrs/format_version", "missing"),
    "unknown version": (
        lambda f: f.attrs.__setitem__("format_version", 99),
        "attrs/format_version",
        f"format version {FORMAT_VERSION}",
    ),
    "bad width": (lambda f: f.attrs.__setitem__("width", 0), "attrs/width", "positive integer"),
    "bad provenance": (lambda f: f.attrs.__setitem__("provenance", "{oops"), "attrs/provenance", "JSON"),
    "wrong dtype": (
        lambda f: _replace(f, "events/x", f["events/x"][()].astype(np.float64)),
        "events/x",
        "dtype float32",
    ),
    "wrong polarity dtype": (
        lambda f: _replace(f, "events/p", f["events/p"][()].astype(np.float32)),
        "events/p",
        "dtype int8",
    ),
    "wrong shape": (lambda f: _replace(f, "events/y", f["events/y"][:-1]), "events/y", "shape"),
    "wrong K shape": (lambda f: _replace(f, "calib/K", np.eye(4)), "calib/K", "shape (3, 3)"),
    "wrong gt shape": (
        lambda f: _replace(f, "gt/depth", f["gt/depth"][:-1]),
        "gt/depth",
        "shape (13, 16, 20)",
    ),
    "wrong gt dtype": (
        lambda f: _replace(f, "gt/rel_pose", f["gt/rel_pose"][()].astype(np.float64)),
        "gt/rel_pose",
        "dtype float32",
    ),
    "unsorted timestamps": (_swap_times, "events/t", "sorted"),
    "event outside its bin": (_event_outside_its_bin, "events/t", "events of bin 3"),
    "nan timestamp": (lambda f: f["events/t"].__setitem__(5, np.nan), "events/t", "finite"),
    "inf last timestamp": (lambda f: f["events/t"].__setitem__(-1, np.inf), "events/t", "finite"),
    "nan coordinate": (lambda f: f["events/x"].__setitem__(9, np.nan), "events/x", "[0, 20)"),
    "x outside sensor": (lambda f: f["events/x"].__setitem__(7, 20.0), "events/x", "[0, 20)"),
    "y negative": (lambda f: f["events/y"].__setitem__(0, -0.5), "events/y", "[0, 16)"),
    "polarity zero": (lambda f: f["events/p"].__setitem__(4, 0), "events/p", "-1 or +1"),
    "offsets not monotone": (
        lambda f: f["bins/offsets"].__setitem__(2, f["bins/offsets"][4] + 1),
        "bins/offsets",
        "non-decreasing",
    ),
    "offsets miss events": (
        lambda f: f["bins/offsets"].__setitem__(-1, f["bins/offsets"][-1] - 1),
        "bins/offsets",
        "number of events",
    ),
    "unsorted edges": (lambda f: f["bins/t_edges"].__setitem__(5, 1.0), "bins/t_edges", "non-decreasing"),
    "zero bins": (
        lambda f: (
            _replace(f, "bins/offsets", np.zeros(1, np.int64)),
            _replace(f, "bins/t_edges", np.zeros(1)),
        ),
        "bins/offsets",
        "non-empty",
    ),
    "zero events": (
        lambda f: [_replace(f, f"events/{k}", f[f"events/{k}"][:0]) for k in "txyp"],
        "events/t",
        "at least one event",
    ),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_bad_files_name_file_and_field(tmp_path, make_sequence, case):
    path = write_sequence(tmp_path / "s.h5", make_sequence())
    breaker, field, expected = BROKEN[case]
    with h5py.File(path, "r+") as f:
        breaker(f)
    with pytest.raises(EvdepthInputError) as err:
        SequenceFile(path)
    message = str(err.value)
    assert str(path) in message and f"'{field}'" in message and expected in message, message


def test_index_check_skips_the_event_scan(tmp_path, make_sequence):
    path = write_sequence(tmp_path / "s.h5", make_sequence())
    with h5py.File(path, "r+") as f:
        _swap_times(f)
    assert SequenceFile(path, check="index").n_bins == 12
    with pytest.raises(EvdepthInputError, match="sorted"):
        SequenceFile(path, check="full")


def test_unreadable_files(tmp_path, make_sequence):
    path = write_sequence(tmp_path / "s.h5", make_sequence())
    data = path.read_bytes()
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(EvdepthInputError, match=rf"{truncated}: field 'file'.*unreadable"):
        SequenceFile(truncated)
    text = tmp_path / "text.h5"
    text.write_text("t,x,y,p\n0,1,2,1\n")
    with pytest.raises(EvdepthInputError, match=rf"{text}: field 'file'.*not HDF5"):
        SequenceFile(text)
    with pytest.raises(EvdepthInputError, match="no such file"):
        SequenceFile(tmp_path / "missing.h5")


def test_non_finite_gt_is_reported_on_read(tmp_path, make_sequence):
    seq = make_sequence()
    path = write_sequence(tmp_path / "s.h5", seq)
    with h5py.File(path, "r+") as f:
        f["gt/flow"][6, 0, 3, 3] = np.nan
        f["gt/depth"][2, 1, 1] = -1.0
    f = SequenceFile(path)
    assert f.read_gt(0, 1)["flow"].shape == (1, 2, 16, 20)  # bins without the bad value read fine
    with pytest.raises(EvdepthInputError, match=r"gt/flow.*finite.*index 6"):
        f.read_gt(4, 8)
    with pytest.raises(EvdepthInputError, match=r"gt/depth.*edge 2"):
        f.read_gt(0, 3)


def test_remove_temp_files_of_given_processes_only(tmp_path):
    (tmp_path / "train").mkdir()
    for name in (
        ".seq_0001.h5.123.abc.tmp",
        ".seq_0002.h5.456.def.tmp",
        "seq_0003.h5",
        ".manifest.json.123.x.tmp",
    ):
        (tmp_path / "train" / name).write_text("x")
    removed = remove_temp_files(tmp_path, {123})
    assert sorted(p.name for p in removed) == [".manifest.json.123.x.tmp", ".seq_0001.h5.123.abc.tmp"]
    left = sorted(p.name for p in (tmp_path / "train").iterdir())
    assert left == [".seq_0002.h5.456.def.tmp", "seq_0003.h5"]
    with atomic_path(tmp_path / "a.txt") as tmp:  # the naming remove_temp_files relies on
        assert tmp.name.startswith(".a.txt.") and tmp.name.split(".")[-3] == str(os.getpid())
        tmp.write_text("done")
    assert (tmp_path / "a.txt").read_text() == "done"
