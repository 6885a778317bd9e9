"""DepthPoseNet (docs/design.md §6): parameter budget, shapes, recurrent state semantics, input checks."""

from pathlib import Path

import pytest
import torch
from torch import nn

from evdepth.errors import EvdepthInputError
from evdepth.model import ConvGRUCell, DepthPoseNet

CONF = Path(__file__).resolve().parents[2] / "conf" / "model" / "depth_pose_net.yaml"


def n_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.fixture
def net() -> DepthPoseNet:
    torch.manual_seed(0)
    return DepthPoseNet()


def test_total_parameter_count(net):
    assert n_params(net) == 430_416


def test_per_part_parameter_counts_match_design_table(net):
    assert [n_params(m) for m in net.encoder] == [1_584, 18_528, 73_920]
    assert n_params(net.memory) == 221_568
    assert [n_params(m) for m in net.depth_head][:2] == [36_928, 576]
    assert [n_params(m) for m in net.pose_head] == [36_928, 36_928, 3_456]
    assert net.depth_head[1].bias is None and net.pose_head[2].bias is None


def test_reflect_padding_and_kernel_sizes(net):
    convs = [m for m in net.modules() if isinstance(m, nn.Conv2d)]
    assert all(c.padding_mode == "reflect" for c in convs)
    assert convs[0].kernel_size == (7, 7) and convs[0].stride == (2, 2)
    assert all(c.kernel_size == (3, 3) for c in convs[1:])


def test_one_input_channel_changes_only_the_stem():
    assert n_params(DepthPoseNet(in_channels=1)) == 430_416 - 16 * 7 * 7


@pytest.mark.parametrize(("batch", "height", "width"), [(1, 40, 48), (2, 64, 80), (1, 128, 160), (3, 96, 64)])
def test_output_shapes_and_positive_depth(net, batch, height, width):
    depth, pose = net(torch.rand(batch, 2, height, width) * 3)
    assert depth.shape == (batch, 1, height, width)
    assert pose.shape == (batch, 6)
    assert net.hidden.shape == (batch, 64, height // 8, width // 8)
    assert (depth > 0).all() and torch.isfinite(pose).all()


def test_output_scales_are_linear(net):
    frame = torch.rand(1, 2, 48, 64)
    scaled = DepthPoseNet(depth_scale=5.0, pose_scale=0.1)
    scaled.load_state_dict(net.state_dict())
    d1, p1 = net(frame)
    d2, p2 = scaled(frame)
    torch.testing.assert_close(d2, 5 * d1)
    torch.testing.assert_close(p2, 10 * p1)


def test_depth_is_upsampled_softplus_of_head(net):
    frame = torch.rand(2, 2, 48, 64)
    depth, _ = net(frame)
    low = nn.functional.softplus(net.depth_head[1](net.depth_head[0](net.hidden)))
    torch.testing.assert_close(depth, nn.functional.interpolate(low, size=(48, 64), mode="bilinear"))


def test_state_is_carried_and_reset(net):
    frame = torch.rand(2, 2, 48, 64)
    d1, p1 = net(frame)
    d2, p2 = net(frame)
    assert not torch.allclose(d1, d2) and not torch.allclose(p1, p2)
    net.reset()
    assert net.hidden is None
    d3, p3 = net(frame)
    torch.testing.assert_close(d3, d1)
    torch.testing.assert_close(p3, p1)


def test_restored_state_continues_the_sequence_exactly(net):
    frames = torch.rand(3, 2, 2, 48, 64)
    net(frames[0])
    saved = net.hidden.clone()
    expected = [net(f) for f in frames[1:]]
    net.reset()
    net.restore(saved)
    for (d, p), f in zip(expected, frames[1:], strict=True):
        d2, p2 = net(f)
        assert torch.equal(d2, d) and torch.equal(p2, p)
    with pytest.raises(EvdepthInputError, match="hidden"):
        net.restore(torch.zeros(2, 32, 6, 8))  # 32 channels, the net has 64


def test_hidden_state_starts_at_zero(net):
    frame = torch.rand(1, 2, 48, 64)
    net(frame)
    expected = net.memory(net.encoder(frame), torch.zeros(1, 64, 6, 8))
    torch.testing.assert_close(net.hidden, expected)


@pytest.mark.parametrize("detach", [False, True])
def test_detach_cuts_the_graph_but_keeps_the_value(net, detach):
    x1 = torch.rand(1, 2, 48, 64, requires_grad=True)
    x2 = torch.rand(1, 2, 48, 64, requires_grad=True)
    net(x1)
    before = net.hidden.detach().clone()
    if detach:
        net.detach()
        torch.testing.assert_close(net.hidden, before)
        assert not net.hidden.requires_grad
    depth, pose = net(x2)
    (depth.mean() + pose.sum()).backward()
    assert x2.grad is not None and x2.grad.abs().sum() > 0
    if detach:
        assert x1.grad is None
    else:
        assert x1.grad is not None and x1.grad.abs().sum() > 0


def test_detach_and_reset_before_first_call_are_harmless(net):
    net.detach()
    net.reset()
    assert net.hidden is None


@pytest.mark.parametrize(("height", "width"), [(44, 64), (48, 60), (47, 47)])
def test_resolution_not_divisible_by_8_is_rejected(net, height, width):
    with pytest.raises(EvdepthInputError, match="divisible by 8"):
        net(torch.rand(1, 2, height, width))


def test_too_small_resolution_is_rejected(net):
    with pytest.raises(EvdepthInputError, match="at least 40"):
        net(torch.rand(1, 2, 32, 64))


def test_wrong_channel_count_is_rejected(net):
    with pytest.raises(EvdepthInputError, match=r"\(B, 2, H, W\)"):
        net(torch.rand(1, 3, 48, 64))


@pytest.mark.parametrize("second", [(2, 2, 48, 64), (1, 2, 56, 64)])
def test_state_shape_change_needs_reset(net, second):
    net(torch.rand(1, 2, 48, 64))
    with pytest.raises(EvdepthInputError, match=r"call reset\(\)"):
        net(torch.rand(*second))
    net.reset()
    depth, _ = net(torch.rand(*second))
    assert depth.shape[-2:] == second[-2:]


def test_hidden_state_is_not_in_the_state_dict(net):
    net(torch.rand(1, 2, 48, 64))
    assert all("hidden" not in key for key in net.state_dict())


def test_convgru_matches_torch_grucell_per_pixel():
    """With only the centre tap of the 3x3 kernels set, the ConvGRU is nn.GRUCell applied per pixel.

    docs/design.md §6 writes h' = (1 − z) h + z n, whereas nn.GRUCell uses h' = (1 − z) n + z h; the two
    agree when the z-gate pre-activations are negated (σ(−a) = 1 − σ(a)).
    """
    torch.manual_seed(1)
    cin, hid = 5, 4
    reference = nn.GRUCell(cin, hid)
    cell = ConvGRUCell(cin, hid)
    sign = torch.ones(3 * hid)
    sign[hid : 2 * hid] = -1
    with torch.no_grad():
        for conv, weight, bias in (
            (cell.conv_x, reference.weight_ih, reference.bias_ih),
            (cell.conv_h, reference.weight_hh, reference.bias_hh),
        ):
            conv.weight.zero_()
            conv.weight[:, :, 1, 1] = weight * sign[:, None]
            conv.bias.copy_(bias * sign)
    x = torch.randn(2, cin, 3, 4)
    h = torch.randn(2, hid, 3, 4)
    out = cell(x, h)
    flat = lambda t: t.permute(0, 2, 3, 1).reshape(-1, t.shape[1])  # noqa: E731
    torch.testing.assert_close(flat(out), reference(flat(x), flat(h)))


def test_hydra_config_instantiates_the_network():
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(CONF)
    assert cfg._target_ == "evdepth.model.DepthPoseNet"
    model = instantiate(cfg)
    assert isinstance(model, DepthPoseNet)
    assert n_params(model) == 430_416
    assert model.depth_scale == cfg.depth_scale and model.pose_scale == cfg.pose_scale
