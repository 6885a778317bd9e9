"""The output thread of inference: order, back-pressure, errors handed back, cancellation."""

from __future__ import annotations

import threading
import time

import pytest

from evdepth.infer.background_worker import BackgroundWorker


def test_items_are_consumed_in_order_in_another_thread():
    seen, threads = [], set()

    def consume(item: int) -> None:
        threads.add(threading.current_thread().name)
        seen.append(item)

    with BackgroundWorker(consume, max_pending=1) as worker:
        for i in range(50):
            worker.put(i)
    assert seen == list(range(50)) and threads == {"evdepth-output"}


def test_the_consumers_error_is_raised_in_the_producer_and_stops_it():
    seen = []

    def consume(item: int) -> None:
        if item == 3:
            raise ValueError("bad frame 3")
        seen.append(item)

    with pytest.raises(ValueError, match="bad frame 3"):
        with BackgroundWorker(consume, max_pending=1) as worker:
            for i in range(1000):
                worker.put(i)
    assert seen == [0, 1, 2]
    with pytest.raises(ValueError, match="bad frame 3"):  # raised at close when nothing more is put
        with BackgroundWorker(consume) as worker:
            worker.put(3)


def test_an_error_in_the_producer_cancels_what_is_queued():
    seen = []

    def consume(item: int) -> None:
        time.sleep(0.05)
        seen.append(item)

    with pytest.raises(KeyboardInterrupt):
        with BackgroundWorker(consume, max_pending=4) as worker:
            for i in range(4):
                worker.put(i)
            raise KeyboardInterrupt
    assert len(seen) < 4 and not any(t.name == "evdepth-output" for t in threading.enumerate())
