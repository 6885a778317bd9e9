"""Learning steps when a loss window has no gradient path: one process skips the step; under DDP the
ranks agree (all step if any rank has a gradient path, all skip if none has) instead of hanging."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from ddp_empty_window_job import run

JOB = Path(__file__).with_name("ddp_empty_window_job.py")


def test_single_process_skips_steps_without_gradient_path(tmp_path):
    record = run(tmp_path, devices=1)
    # Batch 0 has events (2 steps), batch 1 none: its 2 windows are skipped and counted.
    assert record["stepped"] == [True, True, False, False]
    assert record["adam_steps"] == [2] and record["steps_skipped"] == 2.0


@pytest.mark.slow
def test_ddp_ranks_agree_when_one_rank_has_no_gradient_path(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, str(JOB), str(tmp_path), "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group: a hang is ended with both ranks
        env=os.environ | {"PYTHONUNBUFFERED": "1"},
    )
    try:
        output, _ = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        output, _ = proc.communicate()
        pytest.fail("DDP training hung (a rank waits in the gradient all-reduce):\n" + output[-3000:])
    assert proc.returncode == 0, output[-3000:]
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    for record in ranks:
        # Batch 0: rank 0 has a gradient path, so both ranks step; batch 1: neither has, both skip.
        assert record["stepped"] == [True, True, False, False], record
        assert record["adam_steps"] == [2] and record["steps_skipped"] == 2.0, record
    assert ranks[0]["checksum"] == ranks[1]["checksum"]  # the replicas stayed identical
