"""The built-in synthetic event world: textured rooms, forests, flight arenas and streets, ESIM events.

``simulate_sequence(cfg, height=..., width=..., duration=..., bin_duration=..., bin_cap=..., seed=...)``
returns an :class:`evdepth.events.sequence.Sequence` with events and exact ground truth (depth, poses,
relative poses, forward/backward optical flow) at the actual bin edges. Modules, one concern each:
``config`` (SimConfig), ``camera`` (intrinsics, rays), ``rigid`` (poses), ``textures`` (procedural
textures, mip-mapped sampling), ``scene`` (geometry, ray casting; room and forest layouts), ``placement``
(obstacles kept clear of the camera path), ``flight`` and ``street`` (the forward-motion layouts),
``render`` (images), ``trajectory`` (camera motion), ``esim`` (event generation), ``groundtruth`` and
``world`` (the whole pipeline).
"""

from evdepth.sim.config import MOTIONS, SCENE_FAMILIES, SimConfig
from evdepth.sim.world import simulate_sequence

__all__ = ["MOTIONS", "SCENE_FAMILIES", "SimConfig", "simulate_sequence"]
