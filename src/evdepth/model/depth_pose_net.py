"""The recurrent depth and ego-motion network of docs/design.md §6 (430,416 parameters for 2 channels)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from evdepth.checks import check_number, check_positive
from evdepth.errors import input_error
from evdepth.model.blocks import ConvELU, ResidualDown, conv
from evdepth.model.convgru import ConvGRUCell

# The encoder downsamples by 2 three times.
DOWNSAMPLING = 8
# The pose head halves the 1/8 map twice more and then applies a 3x3 reflect-padded conv, which needs
# at least 2 pixels per side: ceil(ceil(H/8 / 2) / 2) >= 2  <=>  H/8 >= 5  <=>  H >= 40.
MIN_INPUT_SIZE = 40


class DepthPoseNet(nn.Module):
    """Recurrent network predicting, per event bin, a dense depth map and a relative camera pose.

    Architecture (ELU, 3x3 reflect-padded convolutions with bias unless noted):
    encoder (7x7/2 conv, two stride-2 residual blocks) -> ConvGRU memory at 1/8 resolution ->
    depth head (conv + ELU, conv without bias -> Softplus -> bilinear x8 upsampling) and
    pose head (two stride-2 convs + ELU, conv without bias to 6 channels, global average pooling).

    Conventions (docs/design.md §5): for bin j the depth is the z-depth at the bin's end edge j + 1
    (scene units, > 0) and the pose is the 6-vector (axis-angle ω [rad], translation t [scene units])
    of the rigid motion mapping a point in the camera frame at edge j + 1 into the frame at edge j.

    The recurrent hidden state (B, hidden_channels, H/8, W/8) persists across calls. Call
    :meth:`detach` after each truncated-BPTT backward step and :meth:`reset` at the end of a sequence.
    A call whose batch size, resolution, dtype or device differs from the stored state raises an error
    instead of silently resetting (a silent reset would hide a misaligned batch of sequences).

    Args:
        in_channels: channels of the input frame (2 = (negative, positive) counts).
        depth_scale: multiplies the Softplus output (sets the initial depth range).
        pose_scale: multiplies the raw pose output (keeps the initial motion small).
        min_depth: added to the depth (scene units, >= 0): a floor that keeps the Softplus out of its
            saturated zero end, where the flow of any translation grows without bound while no gradient
            reaches the depth head (the warp-out collapse, docs/design.md §4.1); 0 = the paper's output.
        encoder_channels: output channels of the stem conv and of the two residual blocks.
        hidden_channels: channels of the ConvGRU hidden state.
        head_channels: channels of the hidden convolutions of the depth and pose heads.
        batch_over_time: :meth:`forward_window` runs the encoder, the GRU's input convolution and the heads
            once over all B · T frames of a window (only the recurrence steps bin by bin); False: T calls of
            :meth:`forward`, the reference path (same values up to float rounding; docs/design.md §12).
        channels_last: keep the convolution weights in channels-last (NHWC) memory format, oneDNN's native
            layout, so that every convolution runs on NHWC activations without layout conversions; False:
            PyTorch's default NCHW, the reference. Changes no parameter or state-dict key, only strides.
    """

    def __init__(
        self,
        in_channels: int = 2,
        depth_scale: float = 1.0,
        pose_scale: float = 0.01,
        min_depth: float = 0.0,
        encoder_channels: Sequence[int] = (16, 32, 64),
        hidden_channels: int = 64,
        head_channels: int = 64,
        batch_over_time: bool = True,
        channels_last: bool = True,
    ) -> None:
        super().__init__()
        self.batch_over_time = bool(batch_over_time)
        encoder_channels = tuple(int(c) for c in encoder_channels)
        if len(encoder_channels) != 3:
            raise input_error("DepthPoseNet", "encoder_channels", "3 channel counts", encoder_channels)
        c1, c2, c3 = encoder_channels
        self.in_channels = int(in_channels)
        self.depth_scale = check_positive("DepthPoseNet", "depth_scale", depth_scale)
        self.pose_scale = check_positive("DepthPoseNet", "pose_scale", pose_scale)
        self.min_depth = check_number("DepthPoseNet", "min_depth", min_depth, low=0)
        self.hidden_channels = int(hidden_channels)

        self.encoder = nn.Sequential(
            ConvELU(self.in_channels, c1, kernel_size=7, stride=2),
            ResidualDown(c1, c2),
            ResidualDown(c2, c3),
        )
        self.memory = ConvGRUCell(c3, self.hidden_channels)
        self.depth_head = nn.Sequential(
            ConvELU(self.hidden_channels, head_channels),
            conv(head_channels, 1, bias=False),
            nn.Softplus(),
        )
        self.pose_head = nn.Sequential(
            ConvELU(self.hidden_channels, head_channels, stride=2),
            ConvELU(head_channels, head_channels, stride=2),
            conv(head_channels, 6, bias=False),
        )
        self.channels_last = bool(channels_last)
        if self.channels_last:
            self.to(memory_format=torch.channels_last)
        self._hidden: Tensor | None = None

    @property
    def hidden(self) -> Tensor | None:
        """The current hidden state (B, hidden_channels, H/8, W/8), or None before the first call."""
        return self._hidden

    def reset(self) -> None:
        """Clear the hidden state; the next call starts from zeros (start of a new sequence)."""
        self._hidden = None

    def restore(self, hidden: Tensor) -> None:
        """Set the hidden state to ``hidden`` (B, hidden_channels, H/8, W/8), e.g. a resumed run's state.

        The next call must then bring frames of that batch size and resolution (checked as usual).
        """
        if not isinstance(hidden, Tensor) or hidden.ndim != 4 or hidden.shape[1] != self.hidden_channels:
            found = tuple(hidden.shape) if isinstance(hidden, Tensor) else type(hidden).__name__
            raise input_error(
                "DepthPoseNet", "hidden", f"a tensor of shape (B, {self.hidden_channels}, H/8, W/8)", found
            )
        # In the weights' memory format: the gates keep the state's layout, so an NCHW state restored into a
        # channels-last net would make every later step convert it.
        memory_format = torch.channels_last if self.channels_last else torch.contiguous_format
        self._hidden = hidden.detach().contiguous(memory_format=memory_format)

    def detach(self) -> None:
        """Cut the autograd graph behind the hidden state, keeping its value (truncated BPTT)."""
        if self._hidden is not None:
            self._hidden = self._hidden.detach()

    def _check_frame(self, frame: Tensor) -> None:
        if frame.ndim != 4 or frame.shape[1] != self.in_channels:
            raise input_error(
                "DepthPoseNet", "frame", f"shape (B, {self.in_channels}, H, W)", tuple(frame.shape)
            )
        height, width = frame.shape[-2:]
        if height % DOWNSAMPLING or width % DOWNSAMPLING:
            raise input_error(
                "DepthPoseNet",
                "frame",
                f"height and width divisible by {DOWNSAMPLING}",
                f"H={height}, W={width}",
            )
        if height < MIN_INPUT_SIZE or width < MIN_INPUT_SIZE:
            raise input_error(
                "DepthPoseNet",
                "frame",
                f"height and width of at least {MIN_INPUT_SIZE}",
                f"H={height}, W={width}",
            )
        if self._hidden is not None:
            expected = (frame.shape[0], self.hidden_channels, height // DOWNSAMPLING, width // DOWNSAMPLING)
            h = self._hidden
            if tuple(h.shape) != expected or h.device != frame.device or h.dtype != frame.dtype:
                raise input_error(
                    "DepthPoseNet",
                    "frame",
                    f"a frame matching the stored hidden state {tuple(h.shape)} ({h.dtype}, {h.device}); "
                    "call reset() before changing batch size, resolution, dtype or device",
                    f"frame {tuple(frame.shape)} ({frame.dtype}, {frame.device})",
                )

    def forward(self, frame: Tensor) -> tuple[Tensor, Tensor]:
        """Advance the recurrent state by one bin.

        Args:
            frame: (B, in_channels, H, W) event count frame; H, W divisible by 8 and >= 40.

        Returns:
            depth: (B, 1, H, W) z-depth at the end of the bin, > ``min_depth``.
            pose: (B, 6) relative pose (ω, t) of the bin (edge j + 1 -> edge j).
        """
        self._check_frame(frame)
        self._hidden = self.memory(self.encoder(frame), self._hidden)
        depth = self.depth_head(self._hidden)
        depth = F.interpolate(depth, scale_factor=DOWNSAMPLING, mode="bilinear", align_corners=False)
        pose = self.pose_head(self._hidden).mean(dim=(2, 3))
        return depth * self.depth_scale + self.min_depth, pose * self.pose_scale

    def forward_window(self, frames: Tensor) -> tuple[Tensor, Tensor]:
        """Advance the recurrent state by the T bins of a window, as T calls of :meth:`forward` would.

        With ``batch_over_time`` the parts that do not depend on the state (encoder, the GRU's input
        convolution, depth and pose heads) run once over all B · T frames: fewer, larger convolutions, whose
        weight gradients the backward then also computes once per window instead of once per bin.

        Args:
            frames: (B, T, in_channels, H, W) event count frames of T consecutive bins.

        Returns:
            depths: (B, T, 1, H, W) z-depth at the end of each bin, > ``min_depth``.
            poses: (B, T, 6) relative pose (ω, t) of each bin.
        """
        if frames.ndim != 5:
            raise input_error(
                "DepthPoseNet", "frames", f"shape (B, T, {self.in_channels}, H, W)", tuple(frames.shape)
            )
        if not self.batch_over_time:
            depths, poses = zip(*(self(frames[:, k]) for k in range(frames.shape[1])), strict=True)
            return torch.stack(depths, dim=1), torch.stack(poses, dim=1)
        self._check_frame(frames[:, 0])
        batch, steps, _, height, width = frames.shape
        features = self.encoder(frames.flatten(0, 1)).unflatten(0, (batch, steps))
        states = self.memory.sequence(features, self._hidden)
        self._hidden = states[:, -1]
        flat = states.flatten(0, 1)
        depth = F.interpolate(
            self.depth_head(flat), scale_factor=DOWNSAMPLING, mode="bilinear", align_corners=False
        )
        pose = self.pose_head(flat).mean(dim=(2, 3))
        depth = depth * self.depth_scale + self.min_depth
        return depth.view(batch, steps, 1, height, width), (pose * self.pose_scale).view(batch, steps, 6)
