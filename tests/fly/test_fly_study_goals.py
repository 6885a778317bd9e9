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
