"""Figures of the speed study (matplotlib, Agg canvas; no global pyplot state).

:func:`plot_cm_study` (like the paper's Figure 2): log-log runtime against events per bin for the phases
warp+splat (with the batched backend's warp and splat parts dashed), backward and total; peak memory of the
total phase; speed-up of the kernel over the naive and the batched backend. Colour = backend, line style =
device. Shaded bands mark the typical events per bin of real datasets (:class:`EventRateBand`).

:func:`plot_pipeline` : one online learning step, stacked by phase, per backend and device.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from evdepth.bench.records import Measurement
from evdepth.viz import save_figure

BACKEND_COLOURS = {"naive": "tab:red", "batched": "tab:blue", "kernel": "tab:green"}
DEVICE_STYLES = {"cpu": "-", "cuda": "--"}
BAND_COLOURS = ("tab:orange", "tab:purple", "tab:brown", "tab:cyan")
#: What the speed-up panel says where the rows hold no kernel case next to another backend's.
NO_SPEEDUP_NOTE = (
    "no speed-up: the kernel and another backend\nwere not measured at the same sizes here\n"
    "(one run: bench.backend=[batched,kernel];\na sweep -m bench.backend=batched,kernel\n"
    "compares its jobs in the sweep folder)"
)


@dataclass(frozen=True)
class EventRateBand:
    """A dataset's typical event rate, ``low``–``high`` events per second, shown as events per bin."""

    name: str
    low_events_per_s: float
    high_events_per_s: float

    def events_per_bin(self, bin_duration_s: float) -> tuple[float, float]:
        return self.low_events_per_s * bin_duration_s, self.high_events_per_s * bin_duration_s


def _series(
    rows: Sequence[Measurement], phase: str, value: str
) -> dict[tuple[str, str], list[tuple[int, float]]]:
    out: dict[tuple[str, str], list[tuple[int, float]]] = defaultdict(list)
    for r in rows:
        v = getattr(r, value)
        if r.study == "cm" and r.phase == phase and v is not None:
            out[(r.backend, r.device)].append((r.events_per_bin, float(v)))
    return {k: sorted(v) for k, v in out.items()}


def _bands(ax, bands: Sequence[EventRateBand], bin_duration_s: float, label: bool) -> None:
    for k, band in enumerate(bands):
        low, high = band.events_per_bin(bin_duration_s)
        ax.axvspan(
            low,
            high,
            color=BAND_COLOURS[k % len(BAND_COLOURS)],
            alpha=0.15,
            lw=0,
            label=f"{band.name} (approx.)" if label else None,
        )


def _line(
    ax,
    points: list[tuple[int, float]],
    backend: str,
    device: str,
    label: str,
    style: str | None = None,
    width: float = 1.8,
) -> None:
    xs, ys = zip(*points, strict=True)
    ax.plot(
        xs,
        ys,
        style or DEVICE_STYLES.get(device, ":"),
        color=BACKEND_COLOURS.get(backend, "black"),
        marker="o",
        ms=3.5,
        lw=width,
        label=label,
    )


def plot_cm_study(
    rows: Sequence[Measurement],
    path: str | os.PathLike,
    bands: Sequence[EventRateBand] = (),
    bin_duration_s: float = 0.02,
    dpi: int = 130,
) -> Path:
    """Write the CM-study figure (see the module docstring) to ``path`` (PNG/PDF/SVG by suffix)."""
    fig = Figure(figsize=(15, 8.5), layout="constrained")
    axes = fig.subplots(2, 3)
    panels = (
        ("warp+splat", "forward: warp + splat"),
        ("backward", "backward"),
        ("total", "total: forward + backward"),
    )
    for ax, (phase, title) in zip(axes[0], panels, strict=True):
        _bands(ax, bands, bin_duration_s, label=phase == "warp+splat")
        for (backend, device), pts in sorted(_series(rows, phase, "median_ms").items()):
            _line(ax, pts, backend, device, f"{backend} ({device})")
        if phase == "warp+splat":
            for part, style in (("warp", ":"), ("splat", "-.")):
                for (backend, device), pts in sorted(_series(rows, part, "median_ms").items()):
                    _line(ax, pts, backend, device, f"{backend} {part} ({device})", style=style, width=1.0)
        ax.set_title(title)
        ax.set_ylabel("median runtime [ms]")

    ax = axes[1, 0]
    _bands(ax, bands, bin_duration_s, label=False)
    for (backend, device), pts in sorted(_series(rows, "total", "peak_mem_mb").items()):
        _line(ax, [(n, max(v, 1e-3)) for n, v in pts], backend, device, f"{backend} ({device})")
    methods = sorted({r.memory_method for r in rows if r.study == "cm" and r.phase == "total"})
    ax.set_title(f"peak memory increase, total\n({', '.join(methods)})", fontsize=9)
    ax.set_ylabel("peak memory increase [MiB]")

    ax = axes[1, 1]
    for phase, style in (("total", None), ("warp+splat", ":")):
        times = _series(rows, phase, "median_ms")
        for device in sorted({d for _, d in times}):
            kernel = dict(times.get(("kernel", device), []))
            for other in ("naive", "batched"):
                ref = dict(times.get((other, device), []))
                pts = [(n, ref[n] / kernel[n]) for n in sorted(set(ref) & set(kernel)) if kernel[n] > 0]
                if pts:
                    _line(ax, pts, other, device, f"vs {other}, {phase} ({device})", style=style)
    ax.set_title("speed-up of the kernel")
    speedup_ax = ax
    if ax.get_legend_handles_labels()[0]:
        _bands(ax, bands, bin_duration_s, label=False)
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_ylabel("runtime ratio other / kernel")
    else:
        ax.text(
            0.5,
            0.5,
            NO_SPEEDUP_NOTE,
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=8,
            wrap=True,
        )

    ax = axes[1, 2]
    _bands(ax, bands, bin_duration_s, label=False)
    for phase, style in (("warp+splat", ":"), ("backward", "-.")):
        for (backend, device), pts in sorted(_series(rows, phase, "peak_mem_mb").items()):
            _line(
                ax,
                [(n, max(v, 1e-3)) for n, v in pts],
                backend,
                device,
                f"{backend} {phase} ({device})",
                style=style,
                width=1.0,
            )
    ax.set_title("peak memory increase per phase")
    ax.set_ylabel("peak memory increase [MiB]")

    for ax in axes.flat:
        if ax is speedup_ax and not ax.get_legend_handles_labels()[0]:
            ax.set_xticks([])
            ax.set_yticks([])
            continue
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("events per bin")
        ax.grid(True, which="major", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6.5, loc="best")
    geometry = sorted(
        {(r.B, r.T, r.H, r.W, r.base, r.padding_fraction, r.threads) for r in rows if r.study == "cm"}
    )
    desc = "; ".join(
        f"B={b}, T={t}, {h}x{w}, base={base}, padding {pad:.0%}, {th} CPU threads"
        for b, t, h, w, base, pad, th in geometry
    )
    builds = ", ".join(sorted({r.kernel_isa for r in rows if r.kernel_isa}))
    fig.suptitle(
        f"CM warp-and-splat speed study ({desc}); kernel build: {builds or 'none'}; "
        f"bands: {bin_duration_s * 1e3:g} ms bins",
        fontsize=10,
    )
    return save_figure(fig, path, dpi)


def plot_pipeline(rows: Sequence[Measurement], path: str | os.PathLike, dpi: int = 130) -> Path:
    """Write a stacked bar chart of the learning step's phases per (backend, device, events per bin)."""
    from evdepth.bench.pipeline import PIPELINE_PHASES

    parts = [p for p in PIPELINE_PHASES if p != "step"]
    cases = sorted({(r.backend, r.device, r.events_per_bin) for r in rows if r.study == "pipeline"})
    by_case = {
        (r.backend, r.device, r.events_per_bin, r.phase): r.median_ms for r in rows if r.study == "pipeline"
    }
    fig = Figure(figsize=(max(5.0, 1.6 * len(cases) + 2.5), 5), layout="constrained")
    ax = fig.subplots()
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:olive", "tab:red", "tab:purple")
    for k, case in enumerate(cases):
        bottom = 0.0
        for part, colour in zip(parts, colours, strict=True):
            value = by_case.get((*case, part), 0.0)
            ax.bar(k, value, bottom=bottom, color=colour, label=part if k == 0 else None)
            bottom += value
        step = by_case.get((*case, "step"))
        if step is not None:
            ax.plot(
                [k - 0.4, k + 0.4],
                [step, step],
                color="black",
                lw=1.5,
                label="whole step" if k == 0 else None,
            )
    ax.set_xticks(range(len(cases)), [f"{b}\n{d}\n{n} ev/bin" for b, d, n in cases], fontsize=8)
    ax.set_ylabel("median time per learning step [ms]")
    geometry = sorted({(r.B, r.T, r.H, r.W, r.base) for r in rows if r.study == "pipeline"})
    builds = ", ".join(sorted({r.kernel_isa for r in rows if r.study == "pipeline" and r.kernel_isa}))
    ax.set_title(
        "online learning step: "
        + "; ".join(f"B={b}, {t} bins, {h}x{w}, base={base}" for b, t, h, w, base in geometry)
        + f"; kernel build: {builds or 'none'}",
        fontsize=9,
    )
    if cases:
        ax.legend(fontsize=7)
    return save_figure(fig, path, dpi)
