"""Convolutional GRU cell (PyTorch GRU gate convention, convolutions instead of matrices)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from evdepth.model.blocks import conv


class ConvGRUCell(nn.Module):
    """ConvGRU: ``a = conv_x(x)``, ``b = conv_h(h)``, each split into (r, z, n) parts, then
    ``r = σ(a_r + b_r)``, ``z = σ(a_z + b_z)``, ``n = tanh(a_n + r ⊙ b_n)``, ``h' = (1 − z) ⊙ h + z ⊙ n``.

    Both convolutions are 3x3 with bias and reflect padding, producing 3 · hidden channels.

    Shapes: x (B, input_channels, H, W), h (B, hidden_channels, H, W) or None (= zeros) -> h' of h's shape.
    """

    def __init__(self, input_channels: int, hidden_channels: int) -> None:
        super().__init__()
        self.hidden_channels = hidden_channels
        self.conv_x = conv(input_channels, 3 * hidden_channels)
        self.conv_h = conv(hidden_channels, 3 * hidden_channels)

    def forward(self, x: Tensor, h: Tensor | None) -> Tensor:
        return self.update(self.conv_x(x), h)

    def update(self, a: Tensor, h: Tensor | None) -> Tensor:
        """The step from the input convolution ``a = conv_x(x)`` (B, 3 · hidden, H, W) and the state h."""
        a_r, a_z, a_n = a.chunk(3, dim=1)
        if h is None:
            # Zeros in a's memory format (channels-last with channels-last weights): a state in another layout
            # than the gates would make every later state, and each conv_h input, need a layout conversion.
            h = torch.zeros_like(a_n)
        b_r, b_z, b_n = self.conv_h(h).chunk(3, dim=1)
        r = torch.sigmoid(a_r + b_r)
        z = torch.sigmoid(a_z + b_z)
        n = torch.tanh(a_n + r * b_n)
        # lerp(h, n, z) = (1 − z) ⊙ h + z ⊙ n in one op (and one in the backward) instead of four; the
        # values agree up to float rounding (docs/design.md §12).
        return torch.lerp(h, n, z)

    def sequence(self, xs: Tensor, h: Tensor | None) -> Tensor:
        """The states after each of T steps: xs (B, T, input_channels, H, W), h as in :meth:`forward` ->
        (B, T, hidden_channels, H, W). The input convolution, which does not depend on the state, runs once
        over all B · T inputs; only ``conv_h`` and the gates run step by step. Channels-last states are
        stacked so that ``flatten(0, 1)`` of the result is a channels-last (B · T, hidden, H, W) view."""
        batch, steps = xs.shape[:2]
        a = self.conv_x(xs.flatten(0, 1)).unflatten(0, (batch, steps))
        # unbind, not a[:, k]: the backward of T selects would write each step's gradient into its own
        # zero-filled copy of the whole (B, T, 3 · hidden, H, W) map and sum the T copies; unbind's backward
        # stacks the T gradients once.
        states = []
        for a_k in a.unbind(1):
            h = self.update(a_k, h)
            states.append(h)
        if h.dim() == 4 and not h.is_contiguous() and h.is_contiguous(memory_format=torch.channels_last):
            # torch.stack would order the memory (B, H, W, T, C), which flatten(0, 1) has to copy into NCHW.
            return torch.stack([s.permute(0, 2, 3, 1) for s in states], dim=1).permute(0, 1, 4, 2, 3)
        return torch.stack(states, dim=1)
