"""Inference on any recording (``evdepth-infer``): the network's depth, the events and their IWE as a video.

- :mod:`evdepth.infer.loop`: :func:`infer_sequence`, the network over one sequence file -> frames;
- :mod:`evdepth.infer.frame_canvas`: one frame (titled panels, the inverse-depth colour bar, the caption);
- :mod:`evdepth.infer.video`: the atomic MP4 writer (OpenCV);
- :mod:`evdepth.infer.live`: streaming to a Rerun viewer (``rerun-sdk``, imported only when used).
"""

from evdepth.infer.loop import InferenceSettings, SequenceInference, infer_sequence

__all__ = ["InferenceSettings", "SequenceInference", "infer_sequence"]
