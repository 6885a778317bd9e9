"""The paper's per-dataset recipes (conf/experiment/{mvsec,dsec,uzh_fpv}.yaml) compose with their dataset
configs into the paper's protocol (docs/paper-protocol.md): ``data_root`` sets ``dataset.root``; bins,
batch sizes, augmentations, splits, the cap and the loss as the supplement's "Training" gives them.

A recipe whose dataset config (conf/dataset/<name>.yaml, from the real-data readers) is not in the tree yet
is skipped, naming the missing file.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from train_helpers import compose_train

import evdepth.conf
from evdepth.errors import EvdepthInputError
from evdepth.events.augment import AugmentConfig

CONF = Path(evdepth.conf.__file__).parent
RECIPES = ["mvsec", "dsec", "uzh_fpv"]
#: The datasets the paper trains with time reversal.
TIME_REVERSED = {"dsec"}
#: Per recipe, the paper's (bin length [s], batch size, bin cap).
PROTOCOL = {
    "mvsec": (0.02, 8, None),
    "dsec": (0.01, 4, 100000),
    "uzh_fpv": (0.01, 8, None),
}


def _require_dataset_config(name: str) -> None:
    path = CONF / "dataset" / f"{name}.yaml"
    if not path.is_file():
        pytest.skip(f"{path} (the {name} reader's dataset config) is not in the tree yet")


@pytest.mark.parametrize("name", RECIPES)
def test_recipe_composes_with_its_dataset_and_data_root(name, tmp_path):
    _require_dataset_config(name)
    cfg = compose_train([f"experiment={name}", f"data_root={tmp_path}"])
    plain = OmegaConf.to_container(cfg, resolve=True)
    assert plain["dataset"]["kind"] == name and plain["dataset"]["root"] == str(tmp_path)
    assert plain["data"]["slice_len"] == 100 and plain["data"]["slice_len"] % plain["loss"]["window"] == 0
    assert plain["trainer"]["max_epochs"] == 50 and plain["schedule"]["lr"] == 1.0e-4
    augment = AugmentConfig(**plain["data"]["augment"])  # exactly the augmentation's keys
    assert {f.name for f in fields(AugmentConfig)} == set(plain["data"]["augment"])
    assert (augment.time_reversal > 0) == (name in TIME_REVERSED)
    assert augment.polarity == 0.5 and augment.left_right == 0.5
    assert plain["logger"]["run_name"] == name
    bin_duration, batch_size, cap = PROTOCOL[name]
    assert plain["dataset"]["bin_duration"] == bin_duration and plain["data"]["batch_size"] == batch_size
    assert plain["dataset"]["bin_cap"] == cap
    assert plain["dataset"]["gt_timing"] == "bin_end" and plain["dataset"]["count_remap"] == "nearest"


@pytest.mark.parametrize("name", RECIPES)
def test_recipe_loss_is_the_papers(name, tmp_path):
    """L_CM + 0.05 L_geo: this project's warp-out guard and depth floor are off (switches, design §4.1)."""
    plain = OmegaConf.to_container(
        compose_train([f"experiment={name}", f"data_root={tmp_path}"]), resolve=True
    )
    assert plain["loss"]["geo_weight"] == 0.05 and plain["loss"]["guard"]["weight"] == 0.0
    assert plain["loss"]["geo_direction"] == "earlier_to_later"  # the paper's D_{0→1}
    assert plain["model"]["min_depth"] == 0.0 and plain["schedule"]["variant"] == "self_supervised"
    assert plain["loss"]["window"] == 10 and plain["loss"]["base"] == 5  # 10 bins, all bin edges
    guarded = compose_train(
        [f"experiment={name}", f"data_root={tmp_path}", "loss.guard.weight=1.0", "model.min_depth=0.1"]
    )
    assert guarded.loss.guard.weight == 1.0 and guarded.model.min_depth == 0.1


def test_recipe_splits_are_the_papers(tmp_path):
    def splits(name):
        cfg = compose_train([f"experiment={name}", f"data_root={tmp_path}"])
        return OmegaConf.to_container(cfg.dataset, resolve=True)

    mvsec = splits("mvsec")
    assert mvsec["sequences"] == {
        "train": ["outdoor_day2"],
        "val": [],
        "test": ["outdoor_day1", "outdoor_night1"],
    }
    assert mvsec["spans"] == {"outdoor_day2": [45.0, 650.0]}
    dsec = splits("dsec")
    train = dsec["sequences"]["train"]
    assert {n.rsplit("_", 1)[0] for n in train} == {
        "interlaken_00",
        *(f"zurich_city_{k:02d}" for k in (4, 5, 6, 7, 8, 11)),
    }
    assert len(train) == 19 and "zurich_city_01_a" not in train and "thun_00_a" not in train
    assert dsec["sequences"]["val"] == ["thun_00_a"] and dsec["bin_cap_splits"] == ["train"]
    evaluate = compose_train(["experiment=dsec", f"data_root={tmp_path}"]).evaluate
    assert evaluate.enabled and evaluate.split == "val"  # thun_00_a, the paper's validation sequence
    uzh = splits("uzh_fpv")
    assert uzh["sequences"]["train"] == [
        *(f"indoor_forward_{k}_davis_with_gt" for k in (3, 5, 6, 7, 9)),
        *(f"indoor_forward_{k}_davis" for k in (8, 11, 12)),
    ]
    assert uzh["sequences"]["val"] == ["indoor_forward_10_davis_with_gt"] and uzh["require_gt"] == [
        "val",
        "test",
    ]
    assert uzh["preprocess"] == "raw_crop_subsample" and uzh["crop"] == [2, 13, 258, 333]
    assert uzh["start_offsets"] == {"indoor_forward_12_davis": 20.0}


@pytest.mark.parametrize("name", RECIPES)
def test_recipe_without_data_root_is_named_by_the_reader(name):
    _require_dataset_config(name)
    from evdepth.data.sources import reader_module

    plain = OmegaConf.to_container(compose_train([f"experiment={name}"]).dataset, resolve=True)
    assert plain["root"] is None
    module = reader_module(name)
    with pytest.raises(EvdepthInputError, match="dataset.root"):
        module.validate(plain)
