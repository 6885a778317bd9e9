"""Loading evaluation weights: Lightning checkpoints, plain state_dicts, and clear errors for mismatches."""

from __future__ import annotations

import builtins
import pickle

import pytest
import torch

from evdepth.errors import EvdepthInputError
from evdepth.eval.weights import load_weights, read_state_dict
from evdepth.model import DepthPoseNet


def _lightning_checkpoint(net: torch.nn.Module, path, step: int = 7) -> None:
    # The layout Lightning writes for a module holding the network as ``self.net``.
    state = {f"net.{k}": v for k, v in net.state_dict().items()}
    torch.save(
        {"state_dict": state, "global_step": step, "epoch": 1, "pytorch-lightning_version": "2.6"}, path
    )


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    pairs = zip(a.state_dict().values(), b.state_dict().values(), strict=True)
    return all(torch.equal(x, y) for x, y in pairs)


def test_lightning_and_plain_checkpoints_load(tmp_path):
    torch.manual_seed(1)
    trained = DepthPoseNet()
    _lightning_checkpoint(trained, tmp_path / "last.ckpt")
    torch.save(trained.state_dict(), tmp_path / "net.pt")
    for name, step in (("last.ckpt", 7), ("net.pt", None)):
        torch.manual_seed(2)
        net = DepthPoseNet()
        assert not _same_weights(net, trained)
        stored = load_weights(net, tmp_path / name)
        assert _same_weights(net, trained), name
        assert stored.global_step == step


def test_shape_mismatch_names_first_key_and_both_shapes(tmp_path):
    other = DepthPoseNet(hidden_channels=32)
    _lightning_checkpoint(other, tmp_path / "small.ckpt")
    net = DepthPoseNet()
    first = next(k for k, v in net.state_dict().items() if other.state_dict()[k].shape != v.shape)
    assert first.startswith("memory.")  # the encoder matches; the ConvGRU is the first to differ
    with pytest.raises(EvdepthInputError) as e:
        load_weights(net, tmp_path / "small.ckpt")
    msg = str(e.value)
    assert f"'{first}'" in msg and "small.ckpt" in msg
    assert str(tuple(net.state_dict()[first].shape)) in msg
    assert str(tuple(other.state_dict()[first].shape)) in msg


def test_missing_and_unexpected_keys(tmp_path):
    state = DepthPoseNet().state_dict()
    missing = dict(state)
    gone = next(iter(missing))
    del missing[gone]
    torch.save(missing, tmp_path / "missing.pt")
    with pytest.raises(EvdepthInputError, match=f"'{gone}'.*missing from the checkpoint"):
        load_weights(DepthPoseNet(), tmp_path / "missing.pt")
    torch.save({**state, "extra.weight": torch.zeros(1)}, tmp_path / "extra.pt")
    with pytest.raises(EvdepthInputError, match="'extra.weight'.*unexpected key"):
        load_weights(DepthPoseNet(), tmp_path / "extra.pt")


def test_a_checkpoint_read_already_is_checked_as_the_file(tmp_path):
    """Callers that read a checkpoint first (the resume checks, the flight's size check) pass its content:
    the same checks run, the errors still name the file, and the file is not read again."""
    torch.manual_seed(3)
    trained = DepthPoseNet()
    _lightning_checkpoint(trained, tmp_path / "last.ckpt")
    content = torch.load(tmp_path / "last.ckpt", weights_only=True)
    (tmp_path / "last.ckpt").unlink()
    net = DepthPoseNet()
    assert load_weights(net, tmp_path / "last.ckpt", checkpoint=content).global_step == 7
    assert _same_weights(net, trained)
    small = {"state_dict": {f"net.{k}": v for k, v in DepthPoseNet(hidden_channels=32).state_dict().items()}}
    with pytest.raises(EvdepthInputError, match=r"small\.ckpt.*'memory\."):
        load_weights(DepthPoseNet(), tmp_path / "small.ckpt", checkpoint=small)


def test_bad_files(tmp_path):
    with pytest.raises(EvdepthInputError, match="no such file"):
        read_state_dict(tmp_path / "nope.ckpt")
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(EvdepthInputError, match="unreadable"):
        read_state_dict(tmp_path / "junk.ckpt")
    torch.save({"state_dict": {"model.w": torch.zeros(1)}}, tmp_path / "foreign.ckpt")
    with pytest.raises(EvdepthInputError, match="prefix 'net.'"):
        read_state_dict(tmp_path / "foreign.ckpt")
    torch.save([1, 2], tmp_path / "list.pt")
    with pytest.raises(EvdepthInputError, match="plain state_dict"):
        read_state_dict(tmp_path / "list.pt")
    # Truncated and pickled-but-not-torch files: torch's multi-line messages become one line.
    _lightning_checkpoint(DepthPoseNet(), tmp_path / "whole.ckpt")
    data = (tmp_path / "whole.ckpt").read_bytes()
    (tmp_path / "truncated.ckpt").write_bytes(data[: len(data) // 2])
    (tmp_path / "pickle.ckpt").write_bytes(pickle.dumps({"a": 1}, protocol=2)[:-3])
    for name in ("junk.ckpt", "truncated.ckpt", "pickle.ckpt"):
        with pytest.raises(EvdepthInputError, match=rf"{name}.*unreadable") as err:
            read_state_dict(tmp_path / name)
        assert "\n" not in str(err.value), name


class Payload:
    """Unpickling this runs code: it creates ``marker``."""

    def __init__(self, marker) -> None:
        self.marker = marker

    def __reduce__(self):
        return (builtins.exec, (f"open({str(self.marker)!r}, 'w').close()",))


def test_a_checkpoint_that_runs_code_is_refused_before_it_runs(tmp_path):
    marker = tmp_path / "pwned"
    _lightning_checkpoint(DepthPoseNet(), tmp_path / "last.ckpt")
    ckpt = torch.load(tmp_path / "last.ckpt", weights_only=True)
    torch.save(ckpt | {"payload": Payload(marker)}, tmp_path / "evil.ckpt")
    with pytest.raises(EvdepthInputError, match=r"evil.ckpt.*needs \['builtins.exec'\]: refused"):
        read_state_dict(tmp_path / "evil.ckpt")
    assert not marker.exists()


def _nan_weights(path, layout: str) -> str:
    """A checkpoint of a DepthPoseNet whose second weight tensor is all NaN; returns that tensor's key."""
    net = DepthPoseNet()
    state = net.state_dict()
    key = [k for k, v in state.items() if v.is_floating_point()][1]
    state[key] = torch.full_like(state[key], float("nan"))
    if layout == "lightning":
        torch.save({"state_dict": {f"net.{k}": v for k, v in state.items()}, "global_step": 3}, path)
    else:
        torch.save(state, path)
    return key


@pytest.mark.parametrize("layout", ["lightning", "plain"])
def test_every_loader_refuses_non_finite_weights_naming_the_tensor(tmp_path, layout):
    """evdepth-eval / evdepth-infer and training's pre-trained start (load_weights), evdepth-fly
    (load_checkpoint_for) and training's resume check (load_weights of the checkpoint it has read): a NaN
    network is refused, never evaluated, flown or trained on."""
    from evdepth.fly.modes import load_checkpoint_for
    from evdepth.train.checkpoints import load_checkpoint

    path = tmp_path / "nan.ckpt"
    key = _nan_weights(path, layout)
    loaders = [
        lambda: load_weights(DepthPoseNet(), path),
        lambda: load_checkpoint_for(DepthPoseNet(), path, 64, 80),
    ]
    if layout == "lightning":
        loaders.append(lambda: load_weights(DepthPoseNet(), path, checkpoint=load_checkpoint(path)))
    for load in loaders:
        with pytest.raises(EvdepthInputError, match=rf"nan\.ckpt.*{key}.*finite weights.*NaN or inf"):
            load()


def test_fly_names_a_folder_given_as_ckpt(tmp_path):
    from evdepth.fly.modes import load_checkpoint_for

    with pytest.raises(EvdepthInputError, match="is a folder"):
        load_checkpoint_for(DepthPoseNet(), tmp_path, 64, 80)
