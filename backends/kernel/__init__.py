"""The kernel CM backend: one per-event routine (``cm_event.h``) compiled as a C++ CPU op and a CUDA op.

Importing this package compiles nothing; the op for a device is built just in time on its first call and
cached (see :mod:`evdepth.backends.kernel.loader`). Entry points ``ops.warp_splat`` and ``ops.cm_loss``
(eager autograd Functions); for ``torch.compile``, the custom ops ``torch.ops.evdepth.warp_splat``,
``warp_splat_backward``, ``cm_loss`` and ``cm_loss_backward`` (see :mod:`evdepth.backends.kernel.ops`).
"""

from evdepth.backends.kernel.backend import DEFAULT_GRAIN, KernelBackend
from evdepth.backends.kernel.loader import (
    KernelBuildError,
    KernelToolchainMissing,
    cpu_extension,
    cuda_extension,
    cuda_unavailable_reason,
)

__all__ = [
    "DEFAULT_GRAIN",
    "KernelBackend",
    "KernelBuildError",
    "KernelToolchainMissing",
    "cpu_extension",
    "cuda_extension",
    "cuda_unavailable_reason",
]
