"""jobs/fly_study.py's goal check: modes without interventions are named, never printed as inf or nan."""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "jobs"))
from fly_study import goal_lines  # noqa: E402  (jobs/fly_study.py)


def _mode(median_m, per_intervention_m, collisions=0) -> dict:
    return {"median_m": median_m, "per_intervention_m": per_intervention_m, "collisions": collisions}


def test_goals_are_checked_on_finite_distances():
    modes = {
        "gt": _mode(9.0, 10.0),
        "pt_ol": _mode(6.0, 7.0),
        "pt": _mode(4.0, 5.0),
        "tfs": _mode(2.0, 3.0),
    }
    lines = goal_lines(modes)
    assert (
        "median distance: ordering GT > PT+OL > PT > TFS met (gt 9.00, pt_ol 6.00, pt 4.00, tfs 2.00)"
        in lines
    )
    assert "median distance: PT+OL / PT = 1.50 (goal >= 1.2): met" in lines
    assert "m per intervention: PT+OL / PT = 1.40 (goal >= 1.2): met" in lines


def test_a_mode_without_interventions_is_named_not_inf_or_nan():
    modes = {
        "gt": _mode(None, math.inf),
        "pt_ol": _mode(None, math.inf),
        "pt": _mode(4.0, 5.0),
        "tfs": _mode(2.0, 3.0, collisions=1),
    }
    lines = goal_lines(modes)
    assert lines[0] == "median distance: goals not checked (gt, pt_ol without interventions)"
    assert lines[1] == "m per intervention: goals not checked (gt, pt_ol without interventions)"
    assert not any("inf" in line or "nan" in line for line in lines)
    del modes["tfs"]
    assert (
        goal_lines(modes)[0]
        == "median distance: goals not checked (gt, pt_ol without interventions; tfs not flown)"
    )


def _interval(ratio, low, high) -> dict:
    return {"ratio": ratio, "low": low, "high": high}


def test_issue_goals_on_ratios_with_intervals_and_gt_wall_share():
    from fly_study import ratio_goal_lines

    ratios = {
        "gt/tfs": {"median_m": _interval(3.5, 2.0, 5.0), "per_intervention_m": _interval(4.0, 2.5, 6.0)},
        "pt/tfs": {"median_m": _interval(1.6, 0.9, 2.4), "per_intervention_m": _interval(1.7, 1.1, 2.2)},
        "pt_ol/pt": {
            "median_m": _interval(1.3, 1.05, 1.6),
            "per_intervention_m": _interval(None, None, None),
        },
    }
    gt = {"interventions": 10, "at_wall": 6, "at_corner": 3}
    lines = ratio_goal_lines({"ratios": ratios, "modes": {"gt": gt}})
    assert "gt/tfs median_m = 3.50 [2.00, 5.00] (goal >= 3.0): met" in lines
    # 1.6 >= 1.5 but the interval reaches below 1: not met.
    assert "pt/tfs median_m = 1.60 [0.90, 2.40] (goal >= 1.5, interval above 1): NOT met" in lines
    assert "pt_ol/pt median_m = 1.30 [1.05, 1.60] (goal >= 1.2, interval above 1): met" in lines
    assert "pt_ol/pt per_intervention_m: undefined (no interventions)" in lines
    assert "GT interventions at walls or corners: 90% of 10 (goal >= 80%): met" in lines
    assert ratio_goal_lines({"ratios": {}, "modes": {}})[0] == "gt/tfs: goal not checked (a mode not flown)"
