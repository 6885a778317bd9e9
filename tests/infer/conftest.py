"""Fixtures of the inference tests: the recordings folder and a checkpoint (infer_helpers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from infer_helpers import lightning_checkpoint, write_recording

from evdepth.model import DepthPoseNet


@pytest.fixture(scope="session")
def recordings(tmp_path_factory) -> Path:
    """A folder with ``recording.h5`` (no GT) and ``with_gt.h5``."""
    root = tmp_path_factory.mktemp("recordings")
    write_recording(root / "recording.h5", 0, gt=False)
    write_recording(root / "with_gt.h5", 1, gt=True)
    return root


@pytest.fixture(scope="session")
def infer_ckpt(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    return lightning_checkpoint(DepthPoseNet(), tmp_path_factory.mktemp("ckpt") / "last.ckpt")
