"""Empty-bin rule and normalised time tau (docs/design.md §2)."""

import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.events.bin_time import is_empty_bin, normalised_time


def test_tau_against_known_positions():
    rng = np.random.default_rng(0)
    tau_true = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0, 1, 50)]))
    t = 1234.5 + 0.01 * tau_true
    tau = normalised_time(t)
    assert tau.dtype == np.float64 and tau.shape == t.shape
    assert tau[0] == 0.0 and tau[-1] == 1.0
    assert np.all((tau >= 0) & (tau <= 1))
    np.testing.assert_allclose(tau, tau_true, atol=1e-8)  # float64 rounding of t at 1234 s
    assert np.all(np.diff(tau) >= 0)


def test_tau_empty_and_errors():
    assert normalised_time(np.zeros(0)).shape == (0,)
    with pytest.raises(EvdepthInputError, match="t_last > t_first"):
        normalised_time(np.full(12, 3.0))
    with pytest.raises(EvdepthInputError, match="sorted"):
        normalised_time(np.array([0.0, 2.0, 1.0]))
    with pytest.raises(EvdepthInputError, match="finite"):
        normalised_time(np.array([0.0, np.nan]))


def test_empty_bin_rule():
    t = np.linspace(0.0, 0.01, 10)
    assert not is_empty_bin(t)  # exactly 10 events spanning time
    assert is_empty_bin(t[:9])  # fewer than 10
    assert is_empty_bin(np.zeros(0))
    assert is_empty_bin(np.full(50, 0.5))  # t_last == t_first, however many events
    t_tied_ends = np.array([0.5] * 5 + [0.5] * 6)
    assert is_empty_bin(t_tied_ends)
    assert not is_empty_bin(t[:3], min_events=3)
    assert is_empty_bin(t[:1], min_events=0)  # one event spans no time
    with pytest.raises(EvdepthInputError, match="min_events"):
        is_empty_bin(t, min_events=-1)
