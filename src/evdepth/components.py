"""The network and the CM backend of a config: the one place evdepth-train and evdepth-eval build them.

Kept out of :mod:`evdepth.train` so that evaluation does not import Lightning (seconds of imports).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig
from torch import nn

from evdepth.backends import CMBackend
from evdepth.errors import EvdepthInputError, input_error


def build_net(model_cfg: DictConfig) -> nn.Module:
    """The network of the ``model`` group (``_target_`` + arguments)."""
    try:
        return hydra.utils.instantiate(model_cfg)
    except hydra.errors.InstantiationException as e:
        raise input_error("model", "_target_", "an importable network class with these arguments", e) from e


def build_backend(backend_cfg: DictConfig, motion: str) -> CMBackend:
    """The CM backend of the ``backend`` group (``_target_: evdepth.backends.get_backend`` and its ``name``)
    with the loss's motion model (``loss.motion``)."""
    try:
        return hydra.utils.instantiate(backend_cfg, motion=motion)
    except hydra.errors.InstantiationException as e:
        cause = e.__cause__ if isinstance(e.__cause__, EvdepthInputError | ImportError) else None
        if cause is not None:
            raise cause from e
        raise input_error("backend", "_target_", "a CM backend factory with these arguments", e) from e
