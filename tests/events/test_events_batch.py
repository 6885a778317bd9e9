"""collate_events: flat ragged layout, z = i + tau, empty bins excluded, errors naming the field."""

import numpy as np
import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.events.batch import EventBatch, collate_events
from evdepth.events.types import Events


def _bin(rng, t0, n, dt=0.01):
    t = np.sort(rng.uniform(t0, t0 + dt, n))
    return Events(t, rng.uniform(0, 16, n), rng.uniform(0, 12, n), rng.choice([-1, 1], n))


def test_layout_and_values():
    rng = np.random.default_rng(0)
    windows = [
        [_bin(rng, 0.0, 30), _bin(rng, 0.01, 4), _bin(rng, 0.02, 50)],  # bin 1 empty (< 10)
        [
            Events(np.full(20, 0.5), np.ones(20), np.ones(20), np.ones(20)),  # t_last == t_first: empty
            _bin(rng, 0.51, 10),
            _bin(rng, 0.52, 11),
        ],
    ]
    batch = collate_events(windows)
    assert batch.B == 2 and batch.T == 3 and len(batch) == 30 + 50 + 10 + 11
    assert batch.xy.dtype == batch.z.dtype == batch.p.dtype == torch.float32
    assert batch.bin.dtype == batch.batch.dtype == torch.int64
    np.testing.assert_array_equal(batch.counts().numpy(), [[30, 0, 50], [0, 10, 11]])
    offset = 0
    for b, window in enumerate(windows):
        for i, ev in enumerate(window):
            if (b, i) in ((0, 1), (1, 0)):
                continue
            sl = slice(offset, offset + len(ev))
            tau_ref = (ev.t - ev.t.min()) / (ev.t.max() - ev.t.min())
            np.testing.assert_allclose(batch.z[sl].numpy(), i + tau_ref, atol=1e-6)
            np.testing.assert_array_equal(batch.xy[sl, 0].numpy(), ev.x)
            np.testing.assert_array_equal(batch.xy[sl, 1].numpy(), ev.y)
            np.testing.assert_array_equal(batch.p[sl].numpy(), ev.p)
            assert torch.all(batch.bin[sl] == i) and torch.all(batch.batch[sl] == b)
            offset += len(ev)
    assert torch.all((batch.z >= batch.bin) & (batch.z <= batch.bin + 1))
    moved = batch.to("cpu")
    assert isinstance(moved, EventBatch) and torch.equal(moved.z, batch.z)


def test_float64_and_all_empty():
    rng = np.random.default_rng(1)
    batch = collate_events([[_bin(rng, 100.0, 12)]], dtype=torch.float64)
    assert batch.z.dtype == torch.float64 and batch.z[0] == 0.0 and batch.z[-1] == 1.0
    empty = collate_events([[_bin(rng, 0.0, 3), Events.empty()]])
    assert len(empty) == 0 and empty.xy.shape == (0, 2) and empty.T == 2


def test_errors_name_the_field():
    rng = np.random.default_rng(2)
    with pytest.raises(EvdepthInputError, match=r"windows\[1\]"):
        collate_events([[_bin(rng, 0, 12), _bin(rng, 0.01, 12)], [_bin(rng, 0, 12)]])
    with pytest.raises(EvdepthInputError, match="'windows'"):
        collate_events([])
    bad = Events(np.linspace(0, 0.01, 12), np.ones(12), np.ones(11), np.ones(12))
    with pytest.raises(EvdepthInputError, match=r"windows\[0\]\[0\]\.y"):
        collate_events([[bad]])
    zero_p = Events(np.linspace(0, 0.01, 12), np.ones(12), np.ones(12), np.zeros(12))
    with pytest.raises(EvdepthInputError, match=r"windows\[0\]\[0\]\.p"):
        collate_events([[zero_p]])
    with pytest.raises(EvdepthInputError, match="windows"):
        collate_events([["not events"]])
