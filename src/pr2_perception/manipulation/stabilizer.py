"""When a scene's recognition is settled enough to act on: the same labels at the same places for a few clouds."""
import logging
from collections import defaultdict
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .pick_place import Detection, centroid


@dataclass(frozen=True)
class StableResult:
    detections: Tuple[Detection, ...]  # those of the frame that made the result stable: plan from these
    frames: int


class ResultStabilizer:
    """Decides when a scene's result is settled enough to write its YAML (once per scene).

    Rule: a frame matches the first frame of the current streak when it has the same labels (as a multiset,
    'unknown' included) and every detection lies within position_tolerance_m of an unused detection with the same
    label there, so centroid jitter of millimetres is tolerated but two clusters swapping labels is not. A frame
    that does not match starts a new streak; a frame without detections (start-up, lost camera) clears the streak
    so an empty result is never locked in. Detections without finite points are left out. update() returns True
    on the frame completing frames_required matching frames in a row, once; later frames return False until reset()
    (call it when the scene changes).
    """

    def __init__(self, frames_required=3, position_tolerance_m=0.02, logger=None):
        if frames_required < 1 or position_tolerance_m < 0:
            raise ValueError("frames_required must be >= 1 and position_tolerance_m >= 0")
        self.frames_required = int(frames_required)
        self.position_tolerance_m = float(position_tolerance_m)
        self.log = logger or logging.getLogger(__name__)
        self.reset()

    def reset(self):
        self.result: Optional[StableResult] = None
        self._anchor, self._count = None, 0

    @property
    def is_stable(self):
        return self.result is not None

    def update(self, detections) -> bool:
        if self.result is not None:
            return False
        frame = defaultdict(list)  # label -> centroids
        for det in detections:
            try:
                frame[det.label].append(np.array(centroid(det.points)))
            except ValueError:
                continue
        if not frame:
            self._anchor, self._count = None, 0
            return False
        if self._anchor is not None and self._matches(frame):
            self._count += 1
        else:
            if self._anchor is not None:
                self.log.info("pick_place: result changed (%s -> %s); counting again",
                              sorted(self._anchor), sorted(frame))
            self._anchor, self._count = frame, 1
        if self._count >= self.frames_required:
            self.result = StableResult(tuple(detections), self._count)
            return True
        return False

    def _matches(self, frame):
        if {k: len(v) for k, v in frame.items()} != {k: len(v) for k, v in self._anchor.items()}:
            return False
        for label, positions in frame.items():
            unused = list(self._anchor[label])
            for p in positions:
                near = [i for i, q in enumerate(unused) if np.linalg.norm(p - q) <= self.position_tolerance_m]
                if not near:
                    return False
                unused.pop(near[0])
        return True
