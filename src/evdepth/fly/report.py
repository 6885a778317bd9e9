"""Results of the flight study: the CSV of every autonomous segment, the per-mode table and the figures.

- ``interventions.csv``: one row per autonomous segment (mode, flight, its index, how it ended, the
  distance flown [m], start and end time [s], where it ended [m]); the segments that ended in an
  intervention are the paper's "distance between interventions".
- :func:`summarise`: per mode the median and quartiles of that distance over all its flights, the counts
  of interventions and collisions, and the distance flown per intervention.
- Figure 5 (left): a boxplot of distance between interventions per mode (:func:`plot_distances`).
- Figure 6: the top view of a flight (:func:`plot_top_view`): obstacles, the autonomous path and the
  piloted path in two colours, interventions marked.

Figures are drawn on matplotlib's Agg canvas (no global pyplot state) and written atomically.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from evdepth.atomic import write_csv_rows
from evdepth.fly.arena import Arena
from evdepth.fly.flight import ENDED_BY_INTERVENTION, FlightRecord
from evdepth.fly.pilot import CAUSE_CORNER, CAUSE_OBSTACLE, CAUSE_WALL
from evdepth.sim.placement import Box
from evdepth.viz import save_figure

#: Columns of ``interventions.csv``.
SEGMENT_FIELDS = (
    "mode",
    "flight",
    "segment",
    "ended_by",
    "cause",
    "distance_m",
    "t_start_s",
    "t_end_s",
    "x_m",
    "y_m",
)
MODE_LABELS = {"gt": "GT", "pt": "PT", "pt_ol": "PT+OL", "tfs": "TFS", "straight": "straight"}
AUTONOMOUS_COLOUR, PILOTED_COLOUR = "tab:blue", "tab:red"
#: ``depth_abs_rel_end`` averages the depth checks from this fraction of a flight's bins on.
END_FRACTION = 0.75


@dataclass(frozen=True)
class ModeSummary:
    """One mode over its flights: distances between interventions [m] (median, quartiles; None if no
    intervention happened), counts, distance flown autonomously per intervention [m] (``inf`` if none),
    and the network's depth against the GT in flight (means over the depth checks of all flights; None in
    mode ``gt``): ``depth_abs_rel`` median-scaled per frame, ``depth_abs_rel_flown`` at the flight's fixed
    depth scale, ``depth_abs_rel_end`` median-scaled over the last quarter of each flight (online
    learning shows as ``depth_abs_rel_end`` < ``depth_abs_rel``), ``depth_abs_rel_constant`` of a constant
    prediction on the same frames (the baseline). ``by_obstacle``, ``at_wall``, ``at_corner``: the
    interventions of each class (:data:`evdepth.fly.pilot.CAUSES`)."""

    mode: str
    flights: int
    interventions: int
    by_obstacle: int
    at_wall: int
    at_corner: int
    collisions: int
    median_m: float | None
    q1_m: float | None
    q3_m: float | None
    autonomous_m: float
    per_intervention_m: float
    learning_steps: int
    depth_abs_rel: float | None = None
    depth_abs_rel_flown: float | None = None
    depth_abs_rel_end: float | None = None
    depth_abs_rel_constant: float | None = None

    def as_row(self) -> dict:
        return asdict(self)


def segment_rows(records: Sequence[FlightRecord]) -> list[dict]:
    """The rows of ``interventions.csv`` (module docstring), flights in the given order."""
    rows = []
    for record in records:
        for k, s in enumerate(record.segments):
            rows.append(
                {
                    "mode": record.mode,
                    "flight": record.seed,
                    "segment": k,
                    "ended_by": s.ended_by,
                    "cause": s.cause,
                    "distance_m": round(s.distance, 6),
                    "t_start_s": round(s.t_start, 6),
                    "t_end_s": round(s.t_end, 6),
                    "x_m": round(s.xy[0], 4),
                    "y_m": round(s.xy[1], 4),
                }
            )
    return rows


def write_segments(path: str | os.PathLike, records: Sequence[FlightRecord]) -> Path:
    """Write ``interventions.csv`` (atomically)."""
    return write_csv_rows(path, SEGMENT_FIELDS, segment_rows(records))


def summarise(mode: str, records: Sequence[FlightRecord]) -> ModeSummary:
    """The :class:`ModeSummary` of ``mode``'s flights ``records``."""
    distances = np.array([s.distance for r in records for s in r.interventions])
    causes = [s.cause for r in records for s in r.interventions]
    autonomous = float(sum(r.autonomous_distance for r in records))
    quartiles = np.percentile(distances, [25, 50, 75]) if distances.size else [None] * 3
    checks = [c for r in records for c in r.depth_checks]
    late = [c for r in records for c in r.depth_checks if c.bin >= END_FRACTION * len(r.piloted)]

    def mean(values: list[float]) -> float | None:
        return float(np.mean(values)) if values else None

    return ModeSummary(
        mode=mode,
        flights=len(records),
        interventions=int(distances.size),
        by_obstacle=causes.count(CAUSE_OBSTACLE),
        at_wall=causes.count(CAUSE_WALL),
        at_corner=causes.count(CAUSE_CORNER),
        collisions=int(sum(r.collisions for r in records)),
        median_m=None if quartiles[1] is None else float(quartiles[1]),
        q1_m=None if quartiles[0] is None else float(quartiles[0]),
        q3_m=None if quartiles[2] is None else float(quartiles[2]),
        autonomous_m=autonomous,
        per_intervention_m=autonomous / distances.size if distances.size else math.inf,
        learning_steps=int(sum(r.learning_steps for r in records)),
        depth_abs_rel=mean([c.abs_rel for c in checks]),
        depth_abs_rel_flown=mean([c.abs_rel_flown for c in checks]),
        depth_abs_rel_end=mean([c.abs_rel for c in late]),
        depth_abs_rel_constant=mean([c.abs_rel_constant for c in checks]),
    )


def format_table(summaries: Sequence[ModeSummary]) -> str:
    """The console table: per mode the median [IQR] distance between interventions [m], counts, the
    distance per intervention [m], the in-flight depth AbsRel (all checks, last quarter), and the PT+OL /
    PT ratio of the medians when both modes ran."""

    def two_decimals(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    labels = [MODE_LABELS.get(s.mode, s.mode) for s in summaries]
    width = max([len("mode"), *map(len, labels)])
    lines = [
        f"{'mode':<{width}} {'flights':>7} {'interv.':>7} {'obst/wall/corner':>16} {'collis.':>7} "
        f"{'median m':>9} {'IQR m':>13} "
        f"{'m/interv.':>10} {'AbsRel':>7} {'AbsRel end':>10}"
    ]
    for s, label in zip(summaries, labels, strict=True):
        iqr = f"{two_decimals(s.q1_m)}-{two_decimals(s.q3_m)}"
        lines.append(
            f"{label:<{width}} {s.flights:>7} {s.interventions:>7} "
            f"{f'{s.by_obstacle}/{s.at_wall}/{s.at_corner}':>16} {s.collisions:>7} "
            f"{two_decimals(s.median_m):>9} {iqr:>13} {s.per_intervention_m:>10.2f} "
            f"{two_decimals(s.depth_abs_rel):>7} {two_decimals(s.depth_abs_rel_end):>10}"
        )
    by_mode = {s.mode: s for s in summaries}
    if "pt" in by_mode and "pt_ol" in by_mode and by_mode["pt"].median_m and by_mode["pt_ol"].median_m:
        lines.append(f"PT+OL / PT median ratio: {by_mode['pt_ol'].median_m / by_mode['pt'].median_m:.2f}")
    return "\n".join(lines)


def plot_distances(path: str | os.PathLike, records_by_mode: dict[str, list[FlightRecord]], dpi: int) -> Path:
    """Figure 5 (left): boxplot of the distance between interventions [m] per mode, every point shown."""
    fig = Figure(figsize=(4.5, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    modes = list(records_by_mode)
    data = [[s.distance for r in records_by_mode[m] for s in r.interventions] for m in modes]
    ax.boxplot([d if d else [np.nan] for d in data], showfliers=False)
    for i, d in enumerate(data, start=1):
        ax.scatter(np.full(len(d), i) + np.linspace(-0.12, 0.12, len(d)), d, s=8, color="k", alpha=0.5)
    ax.set_xticks(range(1, len(modes) + 1), [MODE_LABELS.get(m, m) for m in modes])
    ax.set_ylabel("distance between interventions [m]")
    ax.set_title("closed-loop flights")
    fig.tight_layout()
    return save_figure(fig, path, dpi)


def plot_top_view(path: str | os.PathLike, arena: Arena, record: FlightRecord, dpi: int) -> Path:
    """Figure 6: the arena from above (x right, y up [m]), obstacles grey, the path autonomous (blue) and
    piloted (red, only where the safety pilot flew), interventions as red crosses, the start as a black dot;
    the legend, right of the arena, names only what the flight shows."""
    fig = Figure(figsize=(6.4, 5 * arena.scene.room[1] / arena.scene.room[0] + 0.5), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    room = arena.scene.room
    ax.add_patch(Rectangle((0, 0), room[0], room[1], fill=False, color="k"))
    for obstacle in arena.obstacles:
        if isinstance(obstacle, Box):
            c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * obstacle.half[:2]
            ax.add_patch(Polygon(obstacle.centre[:2] + corners @ np.array([[c, s], [-s, c]]), color="0.6"))
        else:
            ax.add_patch(Circle(tuple(obstacle.xy), obstacle.radius, color="0.4"))
    pieces = np.stack([record.xy[:-1], record.xy[1:]], axis=1)  # (n, 2, 2): one piece per bin
    colours = np.where(record.piloted, PILOTED_COLOUR, AUTONOMOUS_COLOUR)
    ax.add_collection(LineCollection(pieces, colors=list(colours), linewidths=1.2))
    ax.plot(*record.xy[0], "o", color="k", ms=4, label="start")
    ax.plot([], [], color=AUTONOMOUS_COLOUR, label="autonomous")
    if np.any(record.piloted):
        ax.plot([], [], color=PILOTED_COLOUR, label="safety pilot flying")
    ends = [s.xy for s in record.segments if s.ended_by == ENDED_BY_INTERVENTION]
    if ends:
        xs, ys = zip(*ends, strict=True)
        ax.plot(xs, ys, "x", color=PILOTED_COLOUR, ms=6, ls="none", label="intervention")
    # Outside the arena (right of it), so that the legend never hides a part of the path.
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, borderaxespad=0.0)
    ax.set_xlim(-0.2, room[0] + 0.2)
    ax.set_ylim(-0.2, room[1] + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    label = MODE_LABELS.get(record.mode, record.mode)
    ax.set_title(f"{label}, flight {record.seed}: {len(record.interventions)} interventions")
    return save_figure(fig, path, dpi)
