"""Input validation shared by every CM warp-and-splat backend (docs/design.md §3).

Every backend (naive, batched, kernel) calls :func:`validate_cm_inputs` first, so a malformed call fails the
same way everywhere, with a message naming the argument, what was expected and what was found.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass

import torch

from evdepth.errors import input_error

#: The motion models a backend may implement: "iterative" warps through every flow map in turn (§3);
#: "linear" samples the event's own bin's map once, at its original position (the cheaper variant).
MOTION_MODELS: tuple[str, ...] = ("iterative", "linear")

_SOURCE = "warp_splat"
#: The floating dtypes every backend computes in. float16 / bfloat16 are refused alike by all: their 3-4
#: significant digits cannot hold sub-pixel warped positions or the summed IWE counts (naive and batched
#: returned NaN, the kernel refused).
SUPPORTED_DTYPES: tuple[torch.dtype, ...] = (torch.float32, torch.float64)


@dataclass(frozen=True)
class CMShape:
    """Sizes of one warp-and-splat call: B windows, T bins, H x W pixels, N events."""

    batch_size: int
    num_bins: int
    height: int
    width: int
    num_events: int


def check_motion(motion: str, supported: tuple[str, ...] = MOTION_MODELS, source: str = "backend") -> str:
    """Return ``motion`` if it is one of ``supported``, else raise a clear error."""
    if motion not in supported:
        raise input_error(source, "motion", f"one of {list(supported)}", repr(motion))
    return motion


def check_base(base: object, source: str = _SOURCE) -> int:
    """Return ``base`` as a Python int if it is an integer >= 1 (bool and float are rejected)."""
    if isinstance(base, bool) or (isinstance(base, torch.Tensor) and base.dtype == torch.bool):
        raise input_error(source, "base", "an integer >= 1 (bins)", repr(base))
    if isinstance(base, torch.Tensor) and base.numel() == 1 and not base.is_floating_point():
        base = base.item()
    try:
        value = operator.index(base)
    except TypeError:
        raise input_error(source, "base", "an integer >= 1 (bins)", repr(base)) from None
    if value < 1:
        raise input_error(source, "base", "an integer >= 1 (bins)", value)
    return value


def _describe(t: torch.Tensor) -> str:
    return f"shape {tuple(t.shape)}, dtype {t.dtype}, device {t.device}"


def validate_cm_inputs(
    xy: torch.Tensor,
    z: torch.Tensor,
    bin: torch.Tensor,
    p: torch.Tensor,
    batch: torch.Tensor,
    flows: torch.Tensor,
    base: object,
    source: str = _SOURCE,
    check_values: bool = True,
) -> CMShape:
    """Check the arguments of ``warp_splat`` against docs/design.md §3 and return the call's sizes.

    Expected: ``flows`` (B, T, 2, H, W) float32 or float64 (:data:`SUPPORTED_DTYPES`), B, T >= 1,
    H, W >= 2; ``xy`` (N, 2), ``z`` (N,) and ``p`` (N,) of the same dtype and device as ``flows``; ``bin``
    and ``batch`` (N,) int64 on that device; ``batch`` in [0, B), ``bin`` in [0, T), ``z`` in
    [bin, bin + 1], ``xy`` finite, ``p`` nonzero (its sign is the polarity); ``base`` an integer >= 1. N may
    be 0. ``check_values=False`` checks types, shapes, dtypes and devices only (for a backend that checks
    the per-event values its own, faster way and calls this function again, in full, to report a bad value).
    """
    for name, value in (("xy", xy), ("z", z), ("bin", bin), ("p", p), ("batch", batch), ("flows", flows)):
        if not isinstance(value, torch.Tensor):
            raise input_error(source, name, "a torch.Tensor", type(value).__name__)
    if flows.dim() != 5 or flows.shape[2] != 2:
        raise input_error(source, "flows", "shape (B, T, 2, H, W)", tuple(flows.shape))
    if not flows.is_floating_point():
        raise input_error(source, "flows", "a floating dtype", flows.dtype)
    if flows.dtype not in SUPPORTED_DTYPES:
        expected = "dtype float32 or float64 (half precision is not supported: cast to float32)"
        raise input_error(source, "flows", expected, flows.dtype)
    num_windows, num_bins, _, height, width = (int(s) for s in flows.shape)
    if num_windows < 1 or num_bins < 1 or height < 2 or width < 2:
        raise input_error(source, "flows", "B >= 1, T >= 1, H >= 2, W >= 2", tuple(flows.shape))
    base = check_base(base, source)

    if xy.dim() != 2 or xy.shape[1] != 2:
        raise input_error(source, "xy", "shape (N, 2)", tuple(xy.shape))
    n = int(xy.shape[0])
    for name, value in (("z", z), ("bin", bin), ("p", p), ("batch", batch)):
        if tuple(value.shape) != (n,):
            raise input_error(source, name, f"shape ({n},) like xy's first dimension", tuple(value.shape))
    for name, value in (("xy", xy), ("z", z), ("p", p)):
        if value.dtype != flows.dtype or value.device != flows.device:
            raise input_error(
                source, name, f"dtype {flows.dtype} on device {flows.device} like flows", _describe(value)
            )
    for name, value in (("bin", bin), ("batch", batch)):
        if value.dtype != torch.int64 or value.device != flows.device:
            raise input_error(source, name, f"dtype torch.int64 on device {flows.device}", _describe(value))
    if n == 0 or not check_values:
        return CMShape(num_windows, num_bins, height, width, n)

    def first_bad(mask: torch.Tensor) -> int:
        return int(torch.nonzero(mask)[0, 0])

    bad = (batch < 0) | (batch >= num_windows)
    if bool(bad.any()):
        k = first_bad(bad)
        raise input_error(
            source,
            "batch",
            f"values in [0, {num_windows}) (B = flows.shape[0])",
            f"batch[{k}] = {int(batch[k])}",
        )
    bad = (bin < 0) | (bin >= num_bins)
    if bool(bad.any()):
        k = first_bad(bad)
        raise input_error(
            source, "bin", f"values in [0, {num_bins}) (T = flows.shape[1])", f"bin[{k}] = {int(bin[k])}"
        )
    bad = ~((z >= bin) & (z <= bin + 1))  # also catches NaN
    if bool(bad.any()):
        k = first_bad(bad)
        raise input_error(
            source,
            "z",
            "bin time in [bin, bin + 1]",
            f"z[{k}] = {float(z[k])!r} with bin[{k}] = {int(bin[k])}",
        )
    bad = ~torch.isfinite(xy).all(dim=1)
    if bool(bad.any()):
        k = first_bad(bad)
        raise input_error(source, "xy", "finite pixel coordinates", f"xy[{k}] = {xy[k].tolist()}")
    bad = ~torch.isfinite(p) | (p == 0)
    if bool(bad.any()):
        k = first_bad(bad)
        raise input_error(
            source, "p", "polarity -1 or +1 (nonzero; its sign is used)", f"p[{k}] = {float(p[k])}"
        )
    return CMShape(num_windows, num_bins, height, width, n)
