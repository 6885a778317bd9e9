"""The paper's tables: layout of Table 1 (depth MAE per cutoff) and Table 2 (disparity per scale mode), and
their way into eval.json, tables.md and MLflow through ``evdepth-eval``."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from evdepth.apps.eval import run
from evdepth.data.format import write_sequence
from evdepth.errors import EvdepthInputError
from evdepth.eval.evaluate import EvalResult
from evdepth.eval.tables import depth_table, disparity_table, paper_tables, tables_markdown
from evdepth.events.binning import bin_events
from evdepth.events.sequence import Sequence
from evdepth.events.types import Events
from evdepth.model import DepthPoseNet

CUTOFFS = (10.0, 20.0, 30.0)


def _result() -> EvalResult:
    metrics = {
        "mae_10_dense": 1.5,
        "mae_10_events": 1.25,
        "mae_20_dense": 2.0,
        "mae_20_events": 1.75,
        "disp_best_1pe": 20.0,
        "disp_best_2pe": 5.0,
        "disp_best_mae": 1.0,
        "disp_best_rmse": 1.5,
        "disp_best_scale": 300.0,
        "disp_ratio_estimate": 310.0,
    }
    baseline = {"mae_10_dense": 3.0, "mae_10_events": 2.5, "mae_20_dense": 4.0, "mae_20_events": 3.5}
    baseline |= {"disp_best_1pe": 60.0, "disp_best_2pe": 30.0, "disp_best_mae": 3.0, "disp_best_rmse": 4.0}
    return EvalResult(metrics, baseline, {}, n_frames=3, n_skipped=2, n_disparity_frames=3)


def test_table1_layout_without_per_sequence_figures_is_one_pooled_group():
    table = depth_table(_result(), CUTOFFS)
    assert table.columns == ["method", "pixels", "all frames 10 m", "all frames 20 m", "all frames 30 m"]
    assert table.rows == [
        ["model", "masked by events", 1.25, 1.75, None],  # no pixel up to 30 m: no figure, never 0
        ["model", "dense", 1.5, 2.0, None],
        ["constant depth", "masked by events", 2.5, 3.5, None],
        ["constant depth", "dense", 3.0, 4.0, None],
    ]  # no published rows: the paper reports outdoor_day1 / outdoor_night1 only
    lines = table.to_text().splitlines()
    assert lines[0].startswith("Table 1") and "3 frames with GT; 2 edges without" in lines[0]
    assert lines[1].split("  ")[0] == "method" and set(lines[2]) == {"-"}
    assert re.split(r"\s{2,}", lines[3])[:2] == ["model", "masked by events"]
    assert lines[3].split()[-3:] == ["1.250", "1.750", "-"]
    # Figures are right-aligned under their headers.
    assert lines[3].index("1.250") + len("1.250") == lines[1].index("all frames 10 m") + len(
        "all frames 10 m"
    )


def test_table1_has_a_column_group_per_sequence_with_the_published_rows_beside():
    day = {"mae_10_events": 2.0, "mae_10_dense": 1.8, "mae_20_events": 3.0, "mae_20_dense": 2.5}
    night = {"mae_10_events": 3.1, "mae_10_dense": 2.9, "mae_20_events": 3.9, "mae_20_dense": 3.4}
    result = EvalResult(
        {k: (day[k] + night[k]) / 2 for k in day},
        {k: 2 * v for k, v in day.items()},
        {},
        n_frames=4,
        per_sequence={"outdoor_day1": day, "outdoor_night1": night},
        per_sequence_baseline={"outdoor_day1": {k: 2 * v for k, v in day.items()}, "outdoor_night1": {}},
        per_sequence_frames={"outdoor_day1": 2, "outdoor_night1": 2},
    )
    table = depth_table(result, CUTOFFS)
    groups = ["outdoor_day1", "outdoor_night1", "all frames"]
    assert table.columns == ["method", "pixels", *(f"{g} {c} m" for g in groups for c in (10, 20, 30))]
    rows = {tuple(r[:2]): r[2:] for r in table.rows}
    assert rows[("model", "masked by events")] == [2.0, 3.0, None, 3.1, 3.9, None, 2.55, 3.45, None]
    assert rows[("model", "dense")][:2] == [1.8, 2.5] and rows[("model", "dense")][3:5] == [2.9, 3.4]
    # The paper's Table 1 in the column groups of its sequences only.
    assert rows[("published: the paper, masked by events", "masked by events")] == [
        2.25, 3.36, 4.23, 3.25, 3.83, 4.50, None, None, None
    ]  # fmt: skip
    assert rows[("published: the paper, dense", "dense")][:6] == [1.96, 2.67, 3.29, 2.92, 3.56, 4.28]
    assert rows[("published: Zhu et al. 2019", "masked by events")][:3] == [2.72, 3.84, 4.40]
    assert rows[("published: Zhu et al. 2023", "masked by events")][3:6] == [5.55, 4.57, 5.72]
    assert rows[("published: Zhu et al. 2023, with frames (reference)", "masked by events")][0] == 1.40
    assert "outdoor_day1 2, outdoor_night1 2" in table.title


def test_table2_layout_rows_name_their_scale_rule_with_the_published_rows():
    result = _result()
    result.metrics |= {
        "disp_city_1pe": 30.0,
        "disp_city_2pe": 9.0,
        "disp_city_mae": 1.2,
        "disp_city_rmse": 1.7,
    }
    result.metrics |= {"disp_city_scale": 28.6}
    table = disparity_table(result, {"interlaken": 20.2, "thun": 33.9, "zurich_city": 28.6})
    assert table.columns == ["scale rule", "method", "1PE [%]", "2PE [%]", "MAE [px]", "RMSE [px]", "factor"]
    assert table.rows == [
        ["best: one factor for all frames, grid-searched", "model", 20.0, 5.0, 1.0, 1.5, 300.0],
        ["best: one factor for all frames, grid-searched", "constant depth", 60.0, 30.0, 3.0, 4.0, None],
        [
            "per-city: the authors' fixed factor per city (interlaken 20.2, thun 33.9, zurich_city 28.6)",
            "model",
            30.0,
            9.0,
            1.2,
            1.7,
            28.6,
        ],
        ["published: supervised stereo", "Cho et al. 2025", 8.966, 2.345, 0.501, 1.175, None],
        ["published: supervised stereo", "DSEC baseline", 10.92, 2.905, 0.576, 1.381, None],
        ["published: best", "the paper", 82.64, 66.57, 4.583, 5.937, None],
        ["published: approx.", "the paper", 84.92, 70.47, 4.946, 6.274, None],
    ]
    assert any("310" in n and "disparity.approx_ratio" in n for n in table.notes)
    md = tables_markdown([table])
    assert "| scale rule | method | 1PE [%] | 2PE [%] | MAE [px] | RMSE [px] | factor |" in md
    assert "| published: best | the paper | 82.640 | 66.570 | 4.583 | 5.937 | - |" in md
    assert json.loads(json.dumps(table.as_dict()))["rows"][1][-1] is None


def test_tables_absent_without_figures():
    empty = EvalResult({"cm_loss": 1.0}, {"cm_loss": 2.0}, {}, n_frames=0)
    assert depth_table(empty, CUTOFFS) is None and disparity_table(empty) is None
    assert paper_tables(empty, CUTOFFS) == []
    assert [t.title[:7] for t in paper_tables(_result(), CUTOFFS)] == ["Table 1", "Table 2"]


H, W = 40, 48


def _dsec_like_file(path, sequence="thun_01_a", seed=1):
    """12 bins of 10 ms, GT depth at edges 4 and 9 only, DSEC provenance (focal_baseline, sequence)."""
    rng = np.random.default_rng(seed)
    n, count = 12, 12 * 60
    t = np.sort(rng.uniform(0.0, 0.12, count))
    ev = Events(t, rng.uniform(8, W - 9, count), rng.uniform(8, H - 9, count), rng.choice([-1, 1], count))
    depth = np.zeros((n + 1, H, W), np.float32)
    depth[[4, 9]] = 5.0 + 10.0 * np.arange(W)[None, None] / W
    K = np.array([[40.0, 0.0, W / 2], [0.0, 40.0, H / 2], [0.0, 0.0, 1.0]])
    seq = Sequence(
        events=ev,
        bins=bin_events(ev.t, 0.01, t_start=0.0, t_end=0.12),
        K=K,
        height=H,
        width=W,
        depth=depth,
        attrs={"focal_baseline": 50.0, "sequence": sequence},
    )
    return write_sequence(path, seq)


def test_per_sequence_figures_equal_each_sequence_evaluated_alone(tmp_path):
    from evdepth.eval.evaluate import evaluate_sequences
    from evdepth.eval.protocol import EvalSettings

    day = _dsec_like_file(tmp_path / "a.h5", "outdoor_day1", seed=1)
    night = _dsec_like_file(tmp_path / "b.h5", "outdoor_night1", seed=2)
    torch.manual_seed(0)
    net = DepthPoseNet()
    settings = EvalSettings(window=5, base=2)
    both = evaluate_sequences(net, [day, night], "batched", settings, progress=False)
    assert list(both.per_sequence) == ["outdoor_day1", "outdoor_night1"]
    assert both.per_sequence_frames == {"outdoor_day1": 2, "outdoor_night1": 2}
    for name, path in (("outdoor_day1", day), ("outdoor_night1", night)):
        alone = evaluate_sequences(net, [path], "batched", settings, progress=False)
        for key in ("mae_10_events", "mae_20_dense", "mae_30_dense", "abs_rel"):
            assert both.per_sequence[name][key] == pytest.approx(alone.metrics[key])
            assert both.per_sequence_baseline[name][key] == pytest.approx(alone.baseline[key])
    # The pooled figure is the frame mean over both (2 frames each).
    mean = (
        both.per_sequence["outdoor_day1"]["mae_20_dense"]
        + both.per_sequence["outdoor_night1"]["mae_20_dense"]
    )
    assert both.metrics["mae_20_dense"] == pytest.approx(mean / 2)
    table = depth_table(both, CUTOFFS)
    assert table.columns[2] == "outdoor_day1 10 m" and table.columns[-1] == "all frames 30 m"
    published = next(r for r in table.rows if r[0] == "published: the paper, masked by events")
    assert published[2:8] == [2.25, 3.36, 4.23, 3.25, 3.83, 4.50]


def test_per_city_fixed_scales_score_each_sequence_with_its_citys_factor(tmp_path):
    from evdepth.eval.evaluate import evaluate_sequences
    from evdepth.eval.protocol import EvalSettings

    thun = _dsec_like_file(tmp_path / "a.h5", "thun_01_a", seed=1)
    zurich = _dsec_like_file(tmp_path / "b.h5", "zurich_city_12_a", seed=2)
    torch.manual_seed(0)
    net = DepthPoseNet()
    window = {"window": 5, "base": 2}
    cities = {"interlaken": 20.2, "thun": 33.9, "zurich_city": 28.6}
    both = evaluate_sequences(
        net, [thun, zurich], "batched", EvalSettings(**window, city_scales=cities), progress=False
    )
    # Independent reference: each sequence alone in the "approx" mode with its city's factor as the ratio.
    alone = [
        evaluate_sequences(
            net,
            [f],
            "batched",
            EvalSettings(**window, disparity_scales=("approx",), disparity_ratio=r),
            progress=False,
        )
        for f, r in ((thun, 33.9), (zurich, 28.6))
    ]
    for key in ("mae", "rmse", "1pe", "2pe"):
        expected = (alone[0].metrics[f"disp_approx_{key}"] + alone[1].metrics[f"disp_approx_{key}"]) / 2
        assert both.metrics[f"disp_city_{key}"] == pytest.approx(expected)
    assert both.metrics["disp_city_scale"] == pytest.approx((33.9 + 28.6) / 2)
    with pytest.raises(EvdepthInputError, match=r"disparity\.city_scales.*'zurich_city_12_a'"):
        settings = EvalSettings(**window, city_scales={"thun": 33.9})
        evaluate_sequences(net, [zurich], "batched", settings, progress=False)


def test_evdepth_eval_writes_both_tables_into_eval_json_and_tables_md(tmp_path):
    data = tmp_path / "data"
    _dsec_like_file(data / "seq.h5")
    torch.manual_seed(0)
    ckpt = tmp_path / "net.pt"
    torch.save(DepthPoseNet().state_dict(), ckpt)
    overrides = [f"ckpt={ckpt}", f"data_path={data}", "backend=batched", "device=cpu", "progress=false"]
    overrides += ["images.every=null", "loss.window=5", "loss.base=2", "disparity.approx_ratio=40.0"]
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        cfg = compose(config_name="eval", overrides=overrides)
    result, doc = run(cfg, tmp_path / "out")
    assert (result.n_frames, result.n_skipped, result.n_disparity_frames) == (2, 10, 2)
    written = json.loads((tmp_path / "out" / "eval.json").read_text())
    table1, table2 = written["tables"]
    assert table1["columns"][2:] == ["thun_01_a 10 m", "thun_01_a 20 m", "thun_01_a 30 m"]
    assert [row[:2] for row in table1["rows"]][:2] == [["model", "masked by events"], ["model", "dense"]]
    assert table1["rows"][1][2] == pytest.approx(result.metrics["mae_10_dense"])
    assert [[row[0].split(":")[0], row[1]] for row in table2["rows"]] == [
        ["best", "model"],
        ["best", "constant depth"],
        ["approx.", "model"],
        ["median", "model"],
        ["median", "constant depth"],
        ["published", "Cho et al. 2025"],
        ["published", "DSEC baseline"],
        ["published", "the paper"],
        ["published", "the paper"],
    ]
    assert table2["rows"][2][0].endswith(" 40") and table2["rows"][2][-1] == 40.0  # the given ratio
    md = (tmp_path / "out" / "tables.md").read_text()
    assert md.startswith("### Table 1") and "### Table 2" in md


@pytest.mark.slow  # MLflow's SQLite store setup takes ~10 s on this machine
def test_tables_and_metrics_are_logged_to_mlflow(tmp_path):
    from mlflow.tracking import MlflowClient

    from evdepth.eval.result_report import result_document, write_json
    from evdepth.eval.runs import log_evaluation

    (tmp_path / "mlruns").mkdir()
    uri = f"sqlite:///{tmp_path / 'mlruns' / 'mlflow.db'}"
    client = MlflowClient(uri)
    exp = client.create_experiment("tables", artifact_location=(tmp_path / "artifacts").as_uri())
    run_id = client.create_run(exp).info.run_id
    result = _result()
    result.per_sequence = {"outdoor_day1": {"mae_10_events": 1.25}, "outdoor day #2": {"mae_10_events": 2.0}}
    result.per_sequence_baseline = {"outdoor_day1": {"mae_10_events": 2.5}}
    markdown = tables_markdown(paper_tables(result, CUTOFFS))
    json_path = write_json(tmp_path / "eval.json", result_document(result))
    log_evaluation(run_id, uri, result, json_path, None, step=5, tables_markdown=markdown)
    logged = client.get_run(run_id).data.metrics
    assert logged["eval/disp_best_mae"] == 1.0 and logged["eval/baseline/mae_10_events"] == 2.5
    assert logged["eval/seq/outdoor_day1/mae_10_events"] == 1.25
    assert logged["eval/seq/outdoor_day1/baseline/mae_10_events"] == 2.5
    assert logged["eval/seq/outdoor day _2/mae_10_events"] == 2.0
    local = client.download_artifacts(run_id, "eval/tables.md", str(tmp_path / "back"))
    assert open(local).read() == markdown
