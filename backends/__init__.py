"""CM warp-and-splat backends (docs/design.md §3), selected by name.

``get_backend(name, motion)`` returns an object with ``name`` and
``warp_splat(xy, z, bin, p, batch, flows, base) -> (iwe, iwt)``, each output (B, 2, T+1, H, W):

- ``"naive"``: a Python loop over events and steps, the readable oracle (tiny inputs only);
- ``"batched"``: padded tensors warped stage by stage, the paper's batched PyTorch baseline;
- ``"kernel"``: the C++/CUDA op, built just in time on first use (imported lazily here, so importing this
  package never compiles anything).

All backends give identical results and gradients (to ``flows`` only). This package imports neither hydra
nor mlflow.
"""

from __future__ import annotations

from evdepth.backends.base import CMBackend
from evdepth.backends.inputs import MOTION_MODELS, check_motion, validate_cm_inputs

#: Names accepted by :func:`get_backend`.
BACKEND_NAMES: tuple[str, ...] = ("naive", "batched", "kernel")

__all__ = ["BACKEND_NAMES", "MOTION_MODELS", "CMBackend", "get_backend", "validate_cm_inputs"]


def get_backend(name: str, motion: str = "iterative") -> CMBackend:
    """Construct the backend called ``name`` ("naive", "batched" or "kernel") with the given motion model.

    ``motion`` is "iterative" (docs/design.md §3) or "linear" (flow sampled once at the event's position in
    its own bin's map). Raises ``ValueError`` (an ``EvdepthInputError``) for an unknown name or motion, and
    ``ImportError`` if the kernel backend cannot be imported.
    """
    check_motion(motion, source="get_backend")
    if name == "naive":
        from evdepth.backends.naive import NaiveBackend

        return NaiveBackend(motion)
    if name == "batched":
        from evdepth.backends.batched import BatchedBackend

        return BatchedBackend(motion)
    if name == "kernel":
        try:
            from evdepth.backends.kernel import KernelBackend
        except ImportError as exc:
            raise ImportError(f"get_backend('kernel'): the kernel backend cannot be imported: {exc}") from exc
        return KernelBackend(motion)
    from evdepth.errors import input_error

    raise input_error("get_backend", "name", f"one of {list(BACKEND_NAMES)}", repr(name))
