"""The timed phases of one CM-loss evaluation, per backend.

Phases (the CSV column ``phase``):

- ``warp``: positions of every event at every reference, with the autograd graph (batched only: its
  ``BatchedBackend.warp``, padding included);
- ``splat``: bilinear splat of those positions into (iwe, iwt) (batched only: ``batched.splat``);
- ``warp+splat``: the whole ``backend.warp_splat`` call, i.e. the CM op's forward. The kernel fuses warp
  and splat into one C++/CUDA op and the naive backend interleaves them per event, so for these two this is
  the finest split there is;
- ``backward``: ``loss.backward()`` of ``loss = cm_loss(iwe, iwt)``, given the forward graph (the gradient
  w.r.t. ``flows``, through the CM loss, the splat and every warp step);
- ``total``: forward, CM loss and backward from scratch: one CM training evaluation.

Every phase includes the backend's own input validation, as a training step would.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from evdepth.backends import get_backend
from evdepth.backends.inputs import validate_cm_inputs
from evdepth.bench.synthetic_inputs import CMInputs
from evdepth.loss import cm_loss

PHASES: tuple[str, ...] = ("warp", "splat", "warp+splat", "backward", "total")
#: Phases whose split only the batched backend exposes.
BATCHED_ONLY_PHASES: tuple[str, ...] = ("warp", "splat")


@dataclass
class Phase:
    """``run(setup())`` is one measured call; ``setup`` is untimed and makes a fresh state every time."""

    name: str
    setup: Callable[[], Any]
    run: Callable[[Any], object]


def phases_for(backend_name: str, inputs: CMInputs, motion: str = "iterative") -> list[Phase]:
    """The measurable phases of ``backend_name`` on ``inputs``, in the order of :data:`PHASES`."""
    backend = get_backend(backend_name, motion)
    args = inputs.args()
    flows = inputs.flows
    base = inputs.base

    def clear_grad() -> None:
        flows.grad = None

    def forward() -> tuple[Any, Any]:
        return backend.warp_splat(*args, base)

    def loss_graph() -> Any:
        clear_grad()
        return cm_loss(*forward(), backend=backend)

    def total(_: None) -> None:
        cm_loss(*forward(), backend=backend).backward()

    phases: list[Phase] = []
    if backend_name == "batched":
        from evdepth.backends.batched import splat

        shape = validate_cm_inputs(*args, base)
        phases.append(Phase("warp", lambda: None, lambda _: backend.warp(*args)))
        phases.append(
            Phase("splat", lambda: backend.warp(*args), lambda state: splat(state[1], state[0], base, shape))
        )
    phases.append(Phase("warp+splat", lambda: None, lambda _: forward()))
    phases.append(Phase("backward", loss_graph, lambda loss: loss.backward()))
    phases.append(Phase("total", clear_grad, total))
    return phases
