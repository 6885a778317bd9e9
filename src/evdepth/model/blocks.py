"""Convolutional building blocks of the depth/pose network (docs/design.md §6).

All convolutions use reflect padding ("same" size for stride 1, halving for stride 2) and biases
unless stated otherwise; the activation is ELU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def conv(
    in_channels: int, out_channels: int, *, kernel_size: int = 3, stride: int = 1, bias: bool = True
) -> nn.Conv2d:
    """A square convolution with reflect padding of ``kernel_size // 2`` (odd kernels only)."""
    return nn.Conv2d(
        in_channels,
        out_channels,
        kernel_size,
        stride=stride,
        padding=kernel_size // 2,
        padding_mode="reflect",
        bias=bias,
    )


class ConvELU(nn.Sequential):
    """Convolution followed by ELU: (B, in, H, W) -> (B, out, H/stride, W/stride)."""

    def __init__(self, in_channels: int, out_channels: int, *, kernel_size: int = 3, stride: int = 1) -> None:
        super().__init__(conv(in_channels, out_channels, kernel_size=kernel_size, stride=stride), nn.ELU())


class ResidualDown(nn.Module):
    """Residual block that halves the resolution: (B, in, H, W) -> (B, out, H/2, W/2).

    Main path: 3x3 conv stride 2 (in -> out) + ELU, then 3x3 conv (out -> out).
    Skip path: 3x3 conv stride 2 (in -> out). The sum goes through ELU.
    """

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv1 = ConvELU(in_channels, out_channels, stride=2)
        self.conv2 = conv(out_channels, out_channels)
        self.skip = conv(in_channels, out_channels, stride=2)
        self.act = nn.ELU()

    def forward(self, x: Tensor) -> Tensor:
        # conv1's convolution and the skip are both 3x3 stride-2 convolutions of the same reflect-padded x:
        # one padding and one convolution with the two weights stacked (2 · out channels), split after. Fewer,
        # larger convolutions (and one padding backward instead of two); same values up to float rounding.
        first = self.conv1[0]
        both = F.conv2d(
            F.pad(x, (1, 1, 1, 1), mode="reflect"),
            torch.cat([first.weight, self.skip.weight]),
            torch.cat([first.bias, self.skip.bias]),
            stride=2,
        )
        main, skip = both.split(first.out_channels, dim=1)
        return self.act(self.conv2(self.conv1[1](main)) + skip)
