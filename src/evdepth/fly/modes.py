"""The flight modes of the study and the network each one flies with.

| mode    | depth for the controller                 | network start           | learns online |
|---------|------------------------------------------|-------------------------|---------------|
| `gt`    | GT depth at the bin's end edge           | –                       | –             |
| `pt`    | the network                              | the checkpoint (`ckpt`) | no (frozen)   |
| `pt_ol` | the network                              | the checkpoint          | yes           |
| `tfs`   | the network                              | random (seeded)         | yes           |
| `straight` | one constant depth (sees nothing)     | –                       | –             |

``straight`` is the arena's reference without depth: a constant depth gives every controller bin the
same inverse depth, so ψ̇ = 0 and the drone flies straight until the pilot turns it, what a network that
has learned no depth does (TFS; the paper: it "mostly flies in straight lines"). It needs no event camera.

A frozen mode starts every flight afresh (the checkpoint's weights), so its flights are independent
samples. A learning mode starts its first flight from its init (the checkpoint, or a random init seeded by
the flight) and, with ``online.carry_over`` (the default), flies on with what it learned, flight after
flight, as one drone learning over the whole test; without it every flight starts from its init. A
checkpoint written for another sensor size than the flight camera's
is refused: a :class:`~evdepth.model.DepthPoseNet` runs at any size, but what it learned holds only at
the one it was trained on.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from evdepth.errors import input_error
from evdepth.eval.weights import load_torch_file, load_weights


@dataclass(frozen=True)
class ModeSpec:
    """What a mode flies with: a ``network`` (else GT depth, or a ``constant`` depth), from the
    ``checkpoint``, ``learns`` online."""

    network: bool
    checkpoint: bool
    learns: bool
    constant: bool = False


MODES: dict[str, ModeSpec] = {
    "gt": ModeSpec(network=False, checkpoint=False, learns=False),
    "pt": ModeSpec(network=True, checkpoint=True, learns=False),
    "pt_ol": ModeSpec(network=True, checkpoint=True, learns=True),
    "tfs": ModeSpec(network=True, checkpoint=False, learns=True),
    "straight": ModeSpec(network=False, checkpoint=False, learns=False, constant=True),
}


def check_modes(modes: object) -> list[str]:
    """The configured ``modes`` as a list, each one of :data:`MODES` (an error names an unknown one)."""
    if isinstance(modes, str) or not hasattr(modes, "__iter__"):
        raise input_error("modes", "modes", f"a list of modes among {list(MODES)}", repr(modes))
    modes = [str(m) for m in modes]
    if not modes:
        raise input_error("modes", "modes", f"at least one mode among {list(MODES)}", "an empty list")
    for mode in modes:
        if mode not in MODES:
            raise input_error("modes", "modes", f"modes among {list(MODES)}", f"unknown mode {mode!r}")
    if len(set(modes)) != len(modes):
        raise input_error("modes", "modes", "each mode once", modes)
    return modes


def checkpoint_size(stored: object) -> tuple[int, int] | None:
    """(height, width) of the dataset an ``evdepth-train`` checkpoint was trained on, None if not recorded."""
    if not isinstance(stored, Mapping):
        return None
    config = (stored.get("evdepth") or {}).get("config") or {}
    dataset = config.get("dataset") if isinstance(config, Mapping) else None
    if isinstance(dataset, Mapping) and all(isinstance(dataset.get(k), int) for k in ("height", "width")):
        return int(dataset["height"]), int(dataset["width"])
    return None


def load_checkpoint_for(net: nn.Module, ckpt: str | os.PathLike | None, height: int, width: int) -> Path:
    """Load ``ckpt``'s weights into ``net`` after checking it was trained at ``height`` x ``width`` px.

    Raises:
        EvdepthInputError: no checkpoint given, a missing or unreadable file, a checkpoint trained for
            another input size (both sizes named), weights that do not fit the network.
    """
    if ckpt is None:
        raise input_error("ckpt", "ckpt", "a checkpoint file for the modes pt and pt_ol", "null")
    path = Path(str(ckpt)).expanduser()
    if not path.is_file():
        found = (
            "is a folder" if path.is_dir() else "is not a regular file" if path.exists() else "does not exist"
        )
        raise input_error("ckpt", "ckpt", "an existing checkpoint file", f"'{path}' {found}")
    stored = load_torch_file(path)
    size = checkpoint_size(stored)
    if size is not None and size != (height, width):
        raise input_error(
            str(path),
            "dataset.height/width",
            f"a checkpoint trained at the flight camera's {height} x {width} px",
            f"a checkpoint for {size[0]} x {size[1]} px input",
        )
    load_weights(net, path, checkpoint=stored)
    return path


def seeded_init(net_factory, seed: int) -> nn.Module:
    """A fresh network from ``net_factory()`` with its random init drawn from ``seed`` (torch's global
    generator is restored afterwards)."""
    state = torch.random.get_rng_state()
    try:
        torch.manual_seed(seed)
        return net_factory()
    finally:
        torch.random.set_rng_state(state)
