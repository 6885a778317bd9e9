"""DSEC reader (Gehrig et al., RA-L 2021): the left event camera with its disparity ground truth.

This module is the dataset recipe (one :class:`Recording` per listed sequence); the files are read by
:mod:`.dsec_calibration`, :mod:`.dsec_events` and :mod:`.dsec_disparity`.

Layout of one sequence folder ``<root>/<split folder>/<seq>/`` (as the DSEC archives unpack):

- ``events/left/events.h5``: ``events/{p,t,x,y}`` (uint8 0/1, uint32 µs after ``t_offset``, uint16
  column, uint16 row), ``ms_to_idx`` (uint64: index of the first event at or after each millisecond),
  ``t_offset`` (int64 µs, scalar); Blosc-compressed (``hdf5plugin``).
- ``events/left/rectify_map.h5``: ``rectify_map`` float32 (480, 640, 2), the rectified (x, y) in
  ``camRect0`` of each raw pixel, indexed [row, column].
- ``calibration/cam_to_cam.yaml``: ``intrinsics.cam0`` (raw, radtan), ``intrinsics.camRect0``
  (rectified K), ``extrinsics.R_rect0``, ``disparity_to_depth.cams_03`` (OpenCV Q).
- ``disparity/event/*.png`` (optional, absent in test sequences): uint16 disparity × 256 in ``camRect0``
  pixels, 0 = invalid; the sorted names pair with the lines of ``disparity/timestamps.txt`` (µs, the
  clock of ``t + t_offset``).

Times become seconds: ``(t + t_offset) · 1e-6``. Depth = f·b / disparity with f·b = ``Q[2,3] / Q[3,2]``
[px·m] of ``cams_03`` (the event-camera stereo pair). The rectify map is the raw → rectified map of the
camera; its inverse (the rectified → raw map for remapping count frames) comes from the radtan model
with ``R_rect0`` and the ``camRect0`` matrix (:mod:`evdepth.geometry.distortion`).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from evdepth.checks import check_int
from evdepth.data.sources.dsec_calibration import (
    RAW_CAMERA,
    RECTIFIED_CAMERA,
    camera_from_calibration,
    read_calibration,
    read_rectify_map,
)
from evdepth.data.sources.dsec_disparity import (
    DISPARITY_TIMESTAMPS_FILE,
    depth_from_disparity,
    disparity_frames,
    read_disparity,
)
from evdepth.data.sources.dsec_events import MICROSECONDS_PER_SECOND, iter_events, read_event_file_info
from evdepth.data.sources.recording import DepthFrame, EventChunk, Recording
from evdepth.data.sources.sequence_lists import check_folder, dataset_root, sequence_lists
from evdepth.errors import input_error

EVENTS_FILE = Path("events") / "left" / "events.h5"
RECTIFY_MAP_FILE = Path("events") / "left" / "rectify_map.h5"
CALIBRATION_FILE = Path("calibration") / "cam_to_cam.yaml"


def sequence_recording(folder: Path, cfg: dict) -> Recording:
    """The :class:`Recording` of one DSEC sequence folder (module docstring for the layout).

    ``cfg`` is the resolved ``dataset`` config: ``height``, ``width`` (the expected rectified size; a
    calibration for another resolution is an error) and ``chunk_events`` (events per HDF5 slice).
    Depth frames (when the folder has disparity GT) are f·b / disparity at the disparity timestamps.
    """
    folder = Path(folder)
    calibration_path = folder / CALIBRATION_FILE
    calibration = read_calibration(calibration_path)
    for key, found in (("height", calibration.rect_height), ("width", calibration.rect_width)):
        if found != cfg[key]:
            expected = f"the rectified {key} of dataset.{key} = {cfg[key]}"
            raise input_error(
                str(calibration_path), f"intrinsics.{RECTIFIED_CAMERA}.resolution", expected, found
            )
    rectify_path = folder / RECTIFY_MAP_FILE
    raw_to_rect = read_rectify_map(rectify_path, calibration.raw_height, calibration.raw_width)
    camera = camera_from_calibration(calibration, raw_to_rect, str(calibration_path))
    events_path = folder / EVENTS_FILE
    info = read_event_file_info(events_path)
    frames = disparity_frames(folder)
    chunk_events = cfg["chunk_events"]

    def events() -> Iterator[EventChunk]:
        return iter_events(events_path, chunk_events, calibration.raw_height, calibration.raw_width)

    def depth() -> Iterator[DepthFrame]:
        for t_us, png in frames:
            disparity = read_disparity(png, calibration.rect_height, calibration.rect_width)
            yield DepthFrame(
                t=t_us / MICROSECONDS_PER_SECOND,
                depth=depth_from_disparity(disparity, calibration.focal_baseline),
            )

    return Recording(
        name=folder.name,
        camera=camera,
        t_start=info.t_first_us / MICROSECONDS_PER_SECOND,
        # One µs past the last event, so that the half-open span holds every event.
        t_end=(info.t_last_us + 1) / MICROSECONDS_PER_SECOND,
        events=events,
        depth=depth if frames else None,
        focal_baseline=calibration.focal_baseline,
        events_source=str(events_path),
        input_files=tuple(
            str(p)
            for p in (events_path, rectify_path, calibration_path, folder / DISPARITY_TIMESTAMPS_FILE)
            if p.is_file()
        ),
        provenance={
            "source": "dsec",
            "sequence": folder.name,
            "events": str(events_path),
            "rectify_map": str(rectify_path),
            "calibration": str(calibration_path),
            "camera": f"{RAW_CAMERA} rectified to {RECTIFIED_CAMERA}",
            "n_events": info.n_events,
            "t_offset_us": info.t_offset_us,
            "disparity_frames": len(frames),
            "focal_baseline": calibration.focal_baseline,
        },
    )


def _sequence_folder(cfg: dict, split: str, name: str) -> Path:
    return Path(cfg["root"]) / cfg["split_folders"][split] / name


def validate(cfg: dict) -> None:
    """Check a ``dataset=dsec`` config before any file is read: ``root`` an existing folder, every listed
    sequence folder present, ``split_folders`` naming a folder per split, ``chunk_events`` >= 1,
    ``height``/``width`` >= 1."""
    dataset_root(cfg, "the DSEC split folders")
    check_int("dataset.chunk_events", "chunk_events", cfg.get("chunk_events"), low=1)
    for key in ("height", "width"):
        check_int(f"dataset.{key}", key, cfg.get(key), low=1)
    folders = cfg.get("split_folders")
    for split, names in sequence_lists(cfg).items():
        if names and (not isinstance(folders, dict) or not isinstance(folders.get(split), str)):
            raise input_error(
                "dataset.split_folders", split, "the folder (under root) of this split", repr(folders)
            )
        for name in names:
            check_folder(_sequence_folder(cfg, split, name), split, name)


def recordings(cfg: dict) -> list[tuple[str, Recording]]:
    """(split, :class:`Recording`) of every sequence listed in ``dataset.sequences`` (train, val, test)."""
    validate(cfg)
    return [
        (split, sequence_recording(_sequence_folder(cfg, split, name), cfg))
        for split, names in sequence_lists(cfg).items()
        for name in names
    ]
