"""The kernel CM backend: the C++ (CPU) / CUDA op behind the common backend interface (docs/design.md §3)."""

from __future__ import annotations

import torch

from evdepth.backends.base import CMBackend
from evdepth.backends.inputs import CMShape, validate_cm_inputs
from evdepth.backends.kernel import loader, ops
from evdepth.checks import check_int

#: Fewest events per parallel CPU task (``at::parallel_for`` grain): small calls stay on one thread, where
#: starting threads would cost more than it saves. It never changes the results.
DEFAULT_GRAIN = 4096


class KernelBackend(CMBackend):
    """``warp_splat`` by the compiled per-event op, with an analytic backward to ``flows``.

    ``motion`` is "iterative" (docs/design.md §3) or "linear" (flow of the event's bin sampled once at the
    event). ``grain`` (>= 1) is the fewest events per parallel CPU task; results are bit-identical whatever
    the grain and the number of threads. The op is compiled on the first call, not here.
    """

    name = "kernel"

    def __init__(self, motion: str = "iterative", grain: int = DEFAULT_GRAIN) -> None:
        super().__init__(motion)
        self.grain = check_int("kernel backend", "grain", grain, low=1)

    def _validate_inputs(self, xy, z, bin, p, batch, flows, base) -> CMShape:
        """The shared validation, with its per-event value checks (five reductions and host syncs) replaced,
        for float32/float64 CPU inputs, by one pass of the compiled op; only if that pass finds a bad value
        does the shared validation run in full, to raise its usual error naming the first one."""
        shape = validate_cm_inputs(xy, z, bin, p, batch, flows, base, check_values=False)
        if shape.num_events == 0:
            return shape
        if flows.device.type != "cpu" or flows.dtype not in (torch.float32, torch.float64):
            return validate_cm_inputs(xy, z, bin, p, batch, flows, base)
        events = [t.detach().contiguous() for t in (xy, z, bin, p, batch)]
        if not loader.cpu_extension().events_valid(*events, shape.batch_size, shape.num_bins, self.grain):
            validate_cm_inputs(xy, z, bin, p, batch, flows, base)
        return shape

    def own_cm_loss(
        self, iwe: torch.Tensor, iwt: torch.Tensor, eps: float, mean: bool = False
    ) -> torch.Tensor | None:
        """The compiled CM loss (one pass forward, one backward; the mean in the same op) for float32/float64
        CPU images; None (the shared loss) elsewhere."""
        compiled = iwe.device.type == "cpu" and iwe.dtype in (torch.float32, torch.float64)
        if not compiled or iwt.dtype != iwe.dtype:
            return None
        return ops.cm_loss(iwe, iwt, eps, mean)[0]

    def _warp_splat(self, xy, z, bin, p, batch, flows, base: int, shape: CMShape):
        """The compiled op (float32 or float64 flows)."""
        if flows.dtype not in (torch.float32, torch.float64):
            from evdepth.errors import input_error

            raise input_error("warp_splat", "flows", "dtype float32 or float64 (kernel backend)", flows.dtype)
        linear = self.motion == "linear"
        iwe, iwt, *_ = ops.warp_splat(xy, z, bin, p, batch, flows, base, self.grain, linear)
        return iwe, iwt
