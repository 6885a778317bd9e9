"""Run a trained network over a sequence file and write what it sees: a video frame per bin, PNGs, live.

The network runs exactly as in evaluation (:func:`~evdepth.eval.windows.network_windows`: windows of
``window`` bins from bin 0, bin by bin from a zero state, no gradients; no GT is needed or read). Per
window, the events are warped once through the predicted flows to every edge of the window (base = T,
:meth:`~evdepth.eval.windows.NetworkWindow.iwe`); bin j of the window then gets the frame of
:mod:`evdepth.infer.frame_canvas` with its count frame, the IWE at its end edge j + 1 and the depth predicted
there. Every frame goes into the MP4; every ``png_every``-th (bins N - 1, 2N - 1, ...) also into a PNG;
with a :class:`~evdepth.infer.live.RerunStream`, to the viewer too.

The inverse-depth colours have one full scale per sequence: ``1 / near_depth`` when given, else the
inverse of the ``near_percentile``-th percentile of the first window's last depth map, fixed from then on.

The drawing, encoding, PNGs and live logging run in a second thread
(:class:`~evdepth.infer.background_worker.BackgroundWorker`), a window behind the network: on two cores the
network (with one torch thread) and the output each get one.

Timing: wall-clock seconds of the whole loop (reading, network, IWE, drawing, encoding, PNGs, live, until
the video is complete); the main thread's ``network`` (reading a window and running the network over it)
and ``iwe``, and the output thread's ``output`` (overlapping them); ``bins_per_s`` over the whole,
``real_time_factor`` = bins/s x bin duration (>= 1: real time). CPU seconds (less sensitive to a busy
machine than wall time): the ``process``'s, the ``main_thread``'s (the network with one torch thread) and
the ``output_thread``'s; the larger of the two threads' per bin bounds the bins/s on two free cores.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from evdepth.checks import check_int, check_number, check_positive
from evdepth.data.format import SequenceFile
from evdepth.errors import input_error
from evdepth.eval.evaluate import sequence_name
from evdepth.eval.windows import network_windows
from evdepth.events.batch import collate_events
from evdepth.events.types import Events
from evdepth.infer.background_worker import BackgroundWorker
from evdepth.infer.frame_canvas import FrameCanvas, FramePanels, panel_images
from evdepth.infer.live import RerunStream
from evdepth.infer.video import DEFAULT_CODEC, Mp4Writer
from evdepth.loss.window import warp_window
from evdepth.viz import save_png

VIDEO_DIR = "videos"
PNG_DIR = "frames"
#: Image side [px] of :func:`prepare_backend`'s one-event window.
PREPARE_SIZE = 8
#: Windows computed ahead of the output thread (bounded memory: each holds T frames and T + 1 IWEs).
MAX_PENDING_WINDOWS = 2


@dataclass(frozen=True)
class InferenceSettings:
    """What :func:`infer_sequence` runs and writes (conf/infer.yaml).

    - ``window``: bins per window (T, as in training: the IWE's window);
    - ``min_events``: the empty-bin threshold (docs/design.md §2);
    - ``max_bins``: the first bins of the sequence only (None: all);
    - ``png_every``: N, a PNG of bins N - 1, 2N - 1, ... (None: none);
    - ``scale``: panel enlargement; ``near_depth``: depth at full brightness (None: from the data, at the
      ``near_percentile``); ``fps``: video frame rate (None: real time, 1 / bin duration); ``codec``.
    """

    window: int
    min_events: int
    max_bins: int | None = None
    png_every: int | None = None
    scale: int = 1
    near_depth: float | None = None
    near_percentile: float = 1.0
    fps: float | None = None
    codec: str = DEFAULT_CODEC

    def __post_init__(self) -> None:
        src = "infer"
        check_int(src, "window", self.window, low=1)
        check_int(src, "min_events_per_bin", self.min_events, low=0)
        check_int(src, "max_bins", self.max_bins, low=1, allow_none=True)
        check_int(src, "png_every", self.png_every, low=1, allow_none=True)
        check_int(src, "render.scale", self.scale, low=1)
        check_positive(src, "render.near_depth", self.near_depth, allow_none=True)
        check_number(src, "render.near_percentile", self.near_percentile, low=0, high=100)
        check_positive(src, "video.fps", self.fps, allow_none=True)


@dataclass
class SequenceInference:
    """What :func:`infer_sequence` did for one sequence (module docstring for the timing)."""

    name: str
    source: str
    n_bins: int
    bin_duration: float
    fps: float
    frame_size: tuple[int, int]
    inv_depth_max: float
    video: Path
    pngs: list[Path]
    seconds: float
    phase_seconds: dict[str, float] = field(default_factory=dict)
    cpu_seconds: dict[str, float] = field(default_factory=dict)

    @property
    def bins_per_s(self) -> float:
        return self.n_bins / self.seconds if self.seconds > 0 else float("inf")

    @property
    def real_time_factor(self) -> float:
        return self.bins_per_s * self.bin_duration

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "source": self.source,
            "n_bins": self.n_bins,
            "bin_duration": self.bin_duration,
            "fps": self.fps,
            "frame_size": list(self.frame_size),
            "inv_depth_max": self.inv_depth_max,
            "video": str(self.video),
            "pngs": [str(p) for p in self.pngs],
            "seconds": self.seconds,
            "phase_seconds": dict(self.phase_seconds),
            "cpu_seconds": dict(self.cpu_seconds),
            "bins_per_s": self.bins_per_s,
            "real_time_factor": self.real_time_factor,
        }


def prepare_backend(backend: object, device: torch.device, dtype: torch.dtype = torch.float32) -> None:
    """Warp one event once, so that a backend with a compiled op builds or loads it (the kernel's first
    call: seconds, more on a busy machine) before anything is timed."""
    ev = Events(np.zeros(1), np.full(1, PREPARE_SIZE / 2), np.full(1, PREPARE_SIZE / 2), np.ones(1))
    events = collate_events([[ev]], min_events=0, dtype=dtype).to(device)
    flows = torch.zeros((1, 1, 2, PREPARE_SIZE, PREPARE_SIZE), dtype=dtype, device=device)
    warp_window(flows, events, backend, 1)


def _bin_duration(sf: SequenceFile, n: int) -> float:
    """The median bin duration [s] of the first ``n`` bins (> 0, else a clear error)."""
    durations = np.diff(sf.t_edges[: n + 1])
    duration = float(np.median(durations))
    if not duration > 0:
        raise input_error(str(sf.path), "bins/t_edges", "bins of positive duration", f"median {duration} s")
    return duration


def _inverse_depth_scale(depth: np.ndarray, settings: InferenceSettings) -> float:
    if settings.near_depth is not None:
        return 1.0 / settings.near_depth
    valid = depth[np.isfinite(depth) & (depth > 0)]
    if not valid.size:
        return 1.0
    return 1.0 / float(np.percentile(valid, settings.near_percentile))


@dataclass
class _WindowArrays:
    """What the output thread draws of one window (numpy): bins ``start ..``, count frames (T, 2, H, W),
    edge times (T + 1,), the IWE at every edge (2, T + 1, H, W) and the depths (T, H, W)."""

    start: int
    frames: np.ndarray
    t_edges: np.ndarray
    iwe: np.ndarray
    depth: np.ndarray


class _FrameOutput:
    """The output side of :func:`infer_sequence`: per bin, draw the frame and send it to the video, the
    PNGs and the live stream (run in the thread of
    :class:`~evdepth.infer.background_worker.BackgroundWorker`)."""

    def __init__(
        self,
        name: str,
        video: Mp4Writer,
        png_dir: Path,
        height: int,
        width: int,
        settings: InferenceSettings,
        live: RerunStream | None,
        bar: tqdm,
    ) -> None:
        self.name = name
        self.video = video
        self.png_dir = png_dir
        self.settings = settings
        self.live = live
        self.bar = bar
        self.height, self.width = height, width
        self.canvas: FrameCanvas | None = None
        self.pngs: list[Path] = []
        self.seconds = 0.0
        self.cpu_seconds = 0.0

    def __call__(self, window: _WindowArrays) -> None:
        started, started_cpu = time.perf_counter(), time.thread_time()
        settings = self.settings
        if self.canvas is None:
            scale = _inverse_depth_scale(window.depth[-1], settings)
            self.canvas = FrameCanvas(self.height, self.width, settings.scale, scale)
        for j in range(len(window.frames)):
            b = window.start + j
            t = float(window.t_edges[j + 1])
            arrays = FramePanels(window.frames[j], window.iwe[:, j + 1], window.depth[j])
            images = panel_images(arrays, self.canvas.inv_depth_max)
            frame = self.canvas.frame(images, f"{self.name}   t = {t:.3f} s   bin {b}")
            self.video.write(frame)
            if settings.png_every is not None and (b + 1) % settings.png_every == 0:
                self.pngs.append(save_png(self.png_dir / f"bin_{b:06d}.png", frame))
            if self.live is not None:
                self.live.log(self.name, b, t, {**images, "frame": frame})
        self.bar.update(len(window.frames))
        self.seconds += time.perf_counter() - started
        self.cpu_seconds += time.thread_time() - started_cpu


@torch.no_grad()
def infer_sequence(
    net: nn.Module,
    sequence: SequenceFile,
    backend: object,
    out_dir: str | Path,
    settings: InferenceSettings,
    *,
    device: torch.device,
    name: str | None = None,
    live: RerunStream | None = None,
    progress: bool = True,
) -> SequenceInference:
    """Run ``net`` (on ``device``, eval mode) over ``sequence`` and write its video and PNGs under
    ``out_dir`` (``videos/<name>.mp4``, ``frames/<name>/bin_XXXXXX.png``; module docstring).

    Args:
        net: the recurrent network (``net(frame)`` -> depth, pose; ``reset``).
        sequence: an open sequence file (any recording the readers convert; GT is not used).
        backend: the CM backend that warps the events (its ``warp_splat``).
        out_dir: the folder to write into.
        settings: see :class:`InferenceSettings`.
        device: where the network and the CM op run.
        name: the sequence's name in the captions and file names (default:
            :func:`~evdepth.eval.evaluate.sequence_name`).
        live: a Rerun stream to log every frame to as well.
        progress: a tqdm bar over bins.
    """
    name = sequence_name(sequence) if name is None else name
    n = sequence.n_bins if settings.max_bins is None else min(settings.max_bins, sequence.n_bins)
    if n < 1:
        raise input_error(str(sequence.path), "bins", "at least one bin", 0)
    dtype = next(net.parameters(), torch.zeros((), dtype=torch.float32)).dtype
    bin_duration = _bin_duration(sequence, n)
    fps = settings.fps if settings.fps is not None else 1.0 / bin_duration
    out_dir = Path(out_dir)
    video_path = out_dir / VIDEO_DIR / f"{name}.mp4"
    phases = {"network": 0.0, "iwe": 0.0}
    bar = tqdm(total=n, desc=name, unit="bin", disable=not progress)
    start_time, start_cpu, start_main_cpu = time.perf_counter(), time.process_time(), time.thread_time()
    try:
        with Mp4Writer(video_path, fps, settings.codec) as video:
            output = _FrameOutput(
                name, video, out_dir / PNG_DIR / name, sequence.height, sequence.width, settings, live, bar
            )
            with BackgroundWorker(output, max_pending=MAX_PENDING_WINDOWS) as worker:
                windows = network_windows(
                    net,
                    sequence,
                    settings.window,
                    n_bins=n,
                    min_events=settings.min_events,
                    device=device,
                    dtype=dtype,
                )
                tick = time.perf_counter()
                for win in windows:
                    tock = time.perf_counter()
                    phases["network"] += tock - tick
                    iwe = win.iwe(backend, win.flows()).cpu().numpy()  # (2, T + 1, H, W)
                    depth = win.depth[:, 0].cpu().numpy()
                    tick = time.perf_counter()
                    phases["iwe"] += tick - tock
                    worker.put(_WindowArrays(win.start, win.clip.frames, win.clip.t_edges, iwe, depth))
                    tick = time.perf_counter()
    finally:
        bar.close()
    seconds = time.perf_counter() - start_time
    cpu_seconds = {
        "process": time.process_time() - start_cpu,
        "main_thread": time.thread_time() - start_main_cpu,
        "output_thread": output.cpu_seconds,
    }
    return SequenceInference(
        name=name,
        source=str(sequence.path),
        n_bins=n,
        bin_duration=bin_duration,
        fps=fps,
        frame_size=output.canvas.size,
        inv_depth_max=output.canvas.inv_depth_max,
        video=video_path,
        pngs=output.pngs,
        seconds=seconds,
        phase_seconds={**phases, "output": output.seconds},
        cpu_seconds=cpu_seconds,
    )
