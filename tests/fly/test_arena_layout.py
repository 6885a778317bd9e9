"""The arena's obstacle spacing: obstacles keep ``arena.obstacle_gap`` from each other and from the walls."""

from dataclasses import replace

import numpy as np
import pytest

from evdepth.errors import EvdepthInputError
from evdepth.fly.arena import ArenaConfig, build_arena
from evdepth.sim.placement import footprint


def test_every_layout_keeps_the_gap(empty_arena_sim):
    sim = replace(empty_arena_sim, room_length=10.0, room_width=8.0, n_boxes=3, n_poles=3)
    cfg = ArenaConfig(obstacle_gap=1.2)
    for seed in range(4):
        arena = build_arena(sim, cfg, height=16, width=20, seed=seed)
        prints = [footprint(o) for o in arena.obstacles]
        assert len(prints) == 6
        # Independently: every pair of bounding circles and every circle to the walls.
        for i, (c, r) in enumerate(prints):
            assert np.all(c - r >= 1.2) and np.all(np.array([10.0, 8.0]) - c - r >= 1.2)
            for c2, r2 in prints[i + 1 :]:
                assert np.hypot(*(c - c2)) - r - r2 >= 1.2


def test_a_gap_no_layout_meets_is_named(empty_arena_sim):
    sim = replace(empty_arena_sim, n_boxes=4, n_poles=4)
    # 8 obstacles 3 m apart and 3 m from the walls do not fit a 6 x 4 m arena: the simulator names them.
    with pytest.raises(EvdepthInputError, match="n_boxes"):
        build_arena(sim, ArenaConfig(obstacle_gap=3.0), height=16, width=20, seed=0)
