"""Backend selection, shared input validation, import hygiene and the backend config group."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from evdepth.backends import BACKEND_NAMES, CMBackend, get_backend
from evdepth.errors import EvdepthInputError

CONF = Path(__file__).resolve().parents[2] / "conf" / "backend"


def good_args(n: int = 3):
    flows = torch.zeros(2, 3, 2, 5, 6, dtype=torch.float64)
    return dict(
        xy=torch.full((n, 2), 1.5, dtype=torch.float64),
        z=torch.tensor([0.5, 1.0, 2.9], dtype=torch.float64)[:n],
        bin=torch.tensor([0, 1, 2])[:n],
        p=torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64)[:n],
        batch=torch.tensor([0, 1, 1])[:n],
        flows=flows,
        base=2,
    )


BAD = [
    ("xy", lambda a: a["xy"][:, :1], "shape (N, 2)"),
    ("xy", lambda a: a["xy"].float(), "dtype torch.float64"),
    ("xy", lambda a: a["xy"].index_fill(0, torch.tensor([1]), float("nan")), "finite"),
    ("z", lambda a: a["z"][:2], "shape (3,)"),
    ("z", lambda a: a["z"] + 1.5, "[bin, bin + 1]"),
    ("bin", lambda a: a["bin"].int(), "torch.int64"),
    ("bin", lambda a: a["bin"] + 1, "[0, 3)"),
    ("p", lambda a: a["p"] * 0, "nonzero"),
    ("batch", lambda a: a["batch"] + 1, "[0, 2)"),
    ("batch", lambda a: a["batch"] - 1, "[0, 2)"),
    ("flows", lambda a: a["flows"][:, :, :1], "(B, T, 2, H, W)"),
    ("flows", lambda a: a["flows"][0], "(B, T, 2, H, W)"),
    ("flows", lambda a: a["flows"].long(), "floating"),
    ("flows", lambda a: a["flows"].half(), "float32 or float64"),
    ("flows", lambda a: a["flows"].bfloat16(), "float32 or float64"),
    ("base", lambda a: 0, "integer >= 1"),
    ("base", lambda a: 2.0, "integer >= 1"),
    ("base", lambda a: True, "integer >= 1"),
]


@pytest.mark.parametrize("field,corrupt,expected", BAD, ids=[f"{f}-{i}" for i, (f, _, _) in enumerate(BAD)])
def test_bad_input_names_the_argument(backend_name, make_backend, field, corrupt, expected):
    backend = make_backend(backend_name)
    args = good_args()
    args[field] = corrupt(args)
    with pytest.raises(EvdepthInputError) as info:
        backend.warp_splat(**args)
    message = str(info.value)
    assert f"'{field}'" in message and expected in message, message


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_is_refused_alike_by_every_backend(backend_name, make_backend, dtype):
    args = good_args()
    for name in ("xy", "z", "p", "flows"):
        args[name] = args[name].to(dtype)
    with pytest.raises(EvdepthInputError, match=f"'flows'.*float32 or float64.*found {dtype}"):
        make_backend(backend_name).warp_splat(**args)


def test_good_input_and_integer_like_base(backend_name, make_backend):
    backend = make_backend(backend_name)
    assert isinstance(backend, CMBackend) and backend.name == backend_name
    args = good_args()
    iwe, iwt = backend.warp_splat(**args)
    assert iwe.shape == (2, 2, 4, 5, 6) and float(iwe.sum()) > 0
    args["base"] = torch.tensor(2)
    torch.testing.assert_close(backend.warp_splat(**args)[0], iwe)


def test_unknown_backend_and_motion_are_clear_errors():
    with pytest.raises(EvdepthInputError, match="naive.*batched.*kernel.*'fast'"):
        get_backend("fast")
    with pytest.raises(EvdepthInputError, match="motion.*iterative.*linear.*'curved'"):
        get_backend("batched", "curved")
    assert BACKEND_NAMES == ("naive", "batched", "kernel")


def test_backends_import_without_hydra_mlflow_or_kernel_build():
    code = (
        "import sys; import evdepth.backends, evdepth.loss; from evdepth.backends import get_backend; "
        "get_backend('batched'); get_backend('naive'); "
        "bad = [m for m in ('hydra', 'mlflow', 'evdepth.backends.kernel') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@pytest.mark.parametrize("name", ["naive", "batched", "kernel"])
def test_backend_config_group(name):
    """Each option instantiates get_backend by its name (the motion model is the loss group's)."""
    cfg = yaml.safe_load((CONF / f"{name}.yaml").read_text())
    assert cfg == {"_target_": "evdepth.backends.get_backend", "name": name}
    if name != "kernel":
        assert get_backend(cfg["name"], "linear").motion == "linear"
