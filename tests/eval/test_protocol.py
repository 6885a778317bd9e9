"""run_protocol: the held-out evaluation a training config describes, for each kind of stage."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from evdepth.errors import EvdepthInputError
from evdepth.eval.protocol import OFFLINE_SCHEDULE, ONLINE_SCHEDULE, EvalSettings, run_protocol


def _train_config(overrides: list[str]) -> dict:
    with initialize_config_module(config_module="evdepth.conf", version_base="1.3"):
        return OmegaConf.to_container(compose(config_name="train", overrides=overrides), resolve=True)


def test_offline_stage_is_scored_on_evaluate_with_the_learned_window():
    cfg = _train_config(["loss.window=5", "loss.base=3", "evaluate.max_bins=40", "evaluate.sequences=2"])
    protocol = run_protocol(cfg, OFFLINE_SCHEDULE)
    assert (protocol.split, protocol.sequences, protocol.max_bins) == ("test", 2, 40)
    assert protocol.dataset == cfg["dataset"]
    assert protocol.settings(image_every=2) == EvalSettings(
        window=5, base=3, max_bins=40, min_events=10, image_every=2
    )
    assert run_protocol(cfg, None) == protocol  # nothing known about the checkpoint: the offline stage


def test_online_stages_are_scored_on_their_held_out_stream():
    online = run_protocol(_train_config(["schedule=online", "schedule.heldout.max_bins=30"]), ONLINE_SCHEDULE)
    assert (online.split, online.sequences, online.max_bins) == ("test", 1, 30)
    assert online.dataset["name"] == "synthetic_room_noise"
    transfer = _train_config(["schedule=pretrain_online"])
    assert run_protocol(transfer, ONLINE_SCHEDULE).dataset == transfer["schedule"]["stream_dataset"]
    assert run_protocol(transfer, OFFLINE_SCHEDULE).dataset == transfer["dataset"]  # the pretrain stage


def test_a_config_without_the_keys_is_named():
    cfg = _train_config([])
    del cfg["loss"]["base"]
    with pytest.raises(EvdepthInputError, match=r"run x: field 'loss.base'.*missing"):
        run_protocol(cfg, OFFLINE_SCHEDULE, source="run x")
