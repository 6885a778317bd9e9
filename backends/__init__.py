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

import importlib

from evdepth.backends.base import CMBackend
from evdepth.backends.inputs import MOTION_MODELS, check_motion, validate_cm_inputs

#: Backend name -> its class, imported on first use (so importing this package never loads the kernel).
BACKEND_CLASSES: dict[str, str] = {
    "naive": "evdepth.backends.naive.NaiveBackend",
    "batched": "evdepth.backends.batched.BatchedBackend",
    "kernel": "evdepth.backends.kernel.KernelBackend",
}
#: Names accepted by :func:`get_backend`.
BACKEND_NAMES: tuple[str, ...] = tuple(BACKEND_CLASSES)

__all__ = ["BACKEND_NAMES", "MOTION_MODELS", "CMBackend", "get_backend", "validate_cm_inputs"]


def get_backend(name: str, motion: str = "iterative", **options: object) -> CMBackend:
    """Construct the backend called ``name`` ("naive", "batched" or "kernel") with the given motion model.

    The one way a backend is built: the ``backend`` config group instantiates this function
    (``_target_: evdepth.backends.get_backend``, ``name``; ``motion`` from ``loss.motion``). ``motion`` is
    "iterative" (docs/design.md §3) or "linear" (flow sampled once at the event's position in its own bin's
    map); ``options`` go to the backend's class (e.g. the kernel's ``grain``). Raises ``ValueError`` (an
    ``EvdepthInputError``) for an unknown name or motion, and ``ImportError`` if the backend cannot be
    imported.
    """
    check_motion(motion, source="get_backend")
    if name not in BACKEND_CLASSES:
        from evdepth.errors import input_error

        raise input_error("get_backend", "name", f"one of {list(BACKEND_NAMES)}", repr(name))
    module, _, class_name = BACKEND_CLASSES[name].rpartition(".")
    try:
        backend_class = getattr(importlib.import_module(module), class_name)
    except ImportError as exc:
        raise ImportError(f"get_backend({name!r}): the {name} backend cannot be imported: {exc}") from exc
    return backend_class(motion, **options)
