"""DSEC submission writer: uint16 PNGs (disparity x 256) named <sequence>/<index:06d>.png at the test
timestamps, read back exactly; the evaluation-loop wiring and the ``evdepth-eval submission.*`` option."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from evdepth.apps.eval import run
from evdepth.data.format import write_sequence
from evdepth.errors import EvdepthInputError
from evdepth.eval.evaluate import evaluate_sequences
from evdepth.eval.protocol import EvalSettings
from evdepth.eval.submission import (
    SubmissionWriter,
    bin_end_edges,
    encode_disparity,
    nearest_edges,
    plan_sequence,
    read_disparity_png,
    read_timestamps_csv,
    submission_path,
    write_disparity_png,
)
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events
from evdepth.model import DepthPoseNet


def test_encoding_by_hand_and_png_round_trip(tmp_path):
    disparity = np.array([[0.0, 1.0, 12.5, np.nan], [-3.0, 1 / 256, 300.0, 1e6]])
    # 1 -> 256, 12.5 -> 3200, 1/256 -> 1, 300 -> 76800 clipped to 65535; 0, NaN, negative -> 0 (invalid).
    expected = np.array([[0, 256, 3200, 0], [0, 1, 65535, 65535]], np.uint16)
    assert (
        np.array_equal(encode_disparity(disparity), expected)
        and encode_disparity(disparity).dtype == np.uint16
    )
    path = write_disparity_png(submission_path(tmp_path, "thun_01_a", 80), disparity, compression=9)
    assert path == tmp_path / "thun_01_a" / "000080.png"
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and np.array_equal(raw, expected)
    assert np.array_equal(read_disparity_png(path), expected / 256.0)
    assert [p.name for p in tmp_path.rglob("*")] == ["thun_01_a", "000080.png"]  # no temporary left over


def test_timestamp_csv_and_nearest_edges(tmp_path):
    csv = tmp_path / "thun_01_a.csv"
    csv.write_text("# timestamp_us, file_index\n1000000, 0\n1020500, 20\n1050100, 40\n")
    stamps, indices = read_timestamps_csv(csv)
    assert stamps.tolist() == [1000000, 1020500, 1050100] and indices.tolist() == [0, 20, 40]
    edges = np.arange(0.99, 1.061, 0.01)  # 0.99, 1.00, ..., 1.06 s
    assert nearest_edges(edges, stamps * 1e-6, 0.005, "x").tolist() == [1, 3, 6]
    with pytest.raises(EvdepthInputError, match="within 0.005 s"):
        nearest_edges(edges, np.array([1.2]), 0.005, "x")
    plan = plan_sequence("thun_01_a", edges, tmp_path, 0.005)
    assert plan.edges == {1: 0, 3: 20, 6: 40}
    bad = tmp_path / "bad.csv"
    bad.write_text("# timestamp_us, file_index\n1000000; 0\n")
    with pytest.raises(EvdepthInputError, match="line 2"):
        read_timestamps_csv(bad)
    with pytest.raises(EvdepthInputError, match="no such file"):
        plan_sequence("zurich_city_12_a", edges, tmp_path, 0.005)
    with pytest.raises(EvdepthInputError, match=r"submission\.tolerance.*finite number >= 0.*-1"):
        plan_sequence("thun_01_a", edges, tmp_path, -1)


def test_a_submission_dir_that_is_a_file_is_named(tmp_path):
    (tmp_path / "sub").write_text("")
    with pytest.raises(EvdepthInputError, match=r"submission\.dir.*is a file"):
        SubmissionWriter(tmp_path / "sub", [], ratio=100.0, compression=3)


def test_timestamps_take_the_end_of_the_bin_holding_them(tmp_path):
    """The authors' timing: a timestamp in bin k = [e_k, e_k+1) takes the prediction at edge k + 1."""
    (tmp_path / "thun_01_a.csv").write_text(
        "# timestamp_us, file_index\n1000000, 0\n1020500, 20\n1050100, 40\n"
    )
    edges = np.arange(0.99, 1.061, 0.01)  # 0.99, 1.00, ..., 1.06 s
    # 1.0 s starts bin 1 [1.00, 1.01) -> edge 2 (nearest: edge 1); 1.0205 -> bin 3 -> edge 4 (nearest 3);
    # 1.0501 -> bin 6 -> edge 7 (nearest 6).
    assert bin_end_edges(edges, np.array([1.0, 1.0205, 1.0501]), "x").tolist() == [2, 4, 7]
    plan = plan_sequence("thun_01_a", edges, tmp_path, 0.005, timing="bin_end")
    assert plan.edges == {2: 0, 4: 20, 7: 40}
    with pytest.raises(EvdepthInputError, match=r"inside the bins.*1\.06\d*\) s, found 1\.06"):
        bin_end_edges(edges, np.array([1.06]), "x")
    with pytest.raises(EvdepthInputError, match=r"submission\.timing.*'middle'"):
        plan_sequence("thun_01_a", edges, tmp_path, 0.005, timing="middle")


H, W, N_BINS = 40, 48, 10
T0 = 51.0  # s, the DSEC clock of the first edge


def _test_sequence(path, depth_offset: float = 4.0):
    """A DSEC-like test file: 10 bins of 10 ms from T0, no GT, provenance sequence name."""
    rng = np.random.default_rng(2)
    count = N_BINS * 50
    t = np.sort(rng.uniform(T0, T0 + N_BINS * 0.01, count))
    ev = Events(t, rng.uniform(8, W - 9, count), rng.uniform(8, H - 9, count), rng.choice([-1, 1], count))
    K = np.array([[40.0, 0.0, W / 2], [0.0, 40.0, H / 2], [0.0, 0.0, 1.0]])
    bins = bin_events(ev.t, 0.01, t_start=T0, t_end=T0 + N_BINS * 0.01)
    seq = Sequence(events=ev, bins=bins, K=K, height=H, width=W, attrs={"sequence": "zurich_city_14_c"})
    return write_sequence(path, seq)


class EdgeDepthNet(torch.nn.Module):
    """Predicts a constant depth 2 + edge / 4 at the end edge of each bin (edge = calls since reset)."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = torch.nn.Parameter(torch.zeros(1))
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def forward(self, frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        self.calls += 1
        return torch.full((1, 1, H, W), 2.0 + self.calls / 4.0), torch.zeros(1, 6)


def test_writer_puts_ratio_over_depth_at_the_planned_edges(tmp_path):
    path = _test_sequence(tmp_path / "seq.h5")
    stamps = tmp_path / "stamps"
    stamps.mkdir()
    # 51.02 s -> edge 2, 51.0701 s -> edge 7.
    (stamps / "zurich_city_14_c.csv").write_text("# timestamp_us, file_index\n51020000, 20\n51070100, 40\n")
    edges = T0 + 0.01 * np.arange(N_BINS + 1)
    plan = plan_sequence("zurich_city_14_c", edges, stamps, 0.005)
    writer = SubmissionWriter(tmp_path / "sub", [plan], ratio=100.0, compression=3)
    evaluate_sequences(EdgeDepthNet(), [path], "batched", EvalSettings(window=5, base=2), on_depth=writer)
    assert writer.missing() == []
    written = sorted(p.relative_to(tmp_path / "sub").as_posix() for p in (tmp_path / "sub").rglob("*.png"))
    assert written == ["zurich_city_14_c/000020.png", "zurich_city_14_c/000040.png"]
    for index, edge in ((20, 2), (40, 7)):
        # disparity = 100 / (2 + edge / 4): edge 2 -> 40 px -> 10240; edge 7 -> 26.666.. px -> 6827.
        png = cv2.imread(
            str(tmp_path / "sub" / "zurich_city_14_c" / f"{index:06d}.png"), cv2.IMREAD_UNCHANGED
        )
        expected = {20: 10240, 40: 6827}[index]
        assert png.dtype == np.uint16 and png.shape == (H, W) and np.all(png == expected), edge


def test_evdepth_eval_submission_option(tmp_path):
    data = tmp_path / "test"
    _test_sequence(data / "seq_0000.h5")
    stamps = tmp_path / "stamps"
    stamps.mkdir()
    (stamps / "zurich_city_14_c.csv").write_text("# timestamp_us, file_index\n51030000, 0\n51090000, 20\n")
    ckpt = tmp_path / "net.pt"
    torch.save(DepthPoseNet().state_dict(), ckpt)
    common = [f"ckpt={ckpt}", f"data_path={data}", "backend=batched", "device=cpu", "progress=false"]
    common += ["images.every=null", "loss.window=5", "loss.base=2", f"submission.timestamps={stamps}"]

    def cfg(extra):
        with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
            return compose(config_name="eval", overrides=common + extra)

    with pytest.raises(EvdepthInputError, match="approx_ratio"):
        run(cfg([f"submission.dir={tmp_path / 'sub'}"]), tmp_path / "out")
    result, doc = run(
        cfg([f"submission.dir={tmp_path / 'sub'}", "disparity.approx_ratio=200"]), tmp_path / "out"
    )
    assert doc["submission"] == str(tmp_path / "sub") and doc["tables"] == [] and result.n_frames == 0
    pngs = sorted(p.name for p in (tmp_path / "sub" / "zurich_city_14_c").iterdir())
    assert pngs == ["000000.png", "000020.png"]
    disparity = read_disparity_png(tmp_path / "sub" / "zurich_city_14_c" / "000020.png")
    assert disparity.shape == (H, W) and np.all(disparity > 0)
