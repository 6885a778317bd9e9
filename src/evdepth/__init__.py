"""evdepth: self-supervised depth and ego-motion from events by contrast maximization.

Conventions (see docs/design.md): events are (t [s], x, y [px], p in {-1, +1}); count frames are
(negative, positive) channels; flow is in pixels per bin; relative pose per bin maps points in the
camera frame at the bin's end edge into the camera frame at its start edge.
"""

__version__ = "0.1.0"
