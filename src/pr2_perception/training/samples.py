"""How a captured training cloud becomes the sample the classifier learns from.

Training clouds go through the run-time pipeline's own stages (voxel grid with its per-voxel minimum, statistical
outlier removal, Euclidean clustering, same backend and parameters as config/perception.yaml), so a training sample
is exactly what the classifier sees at run time: a downsampled 1 cm cluster. Only the two stages that need a table
change: the passthrough becomes a box around the spot where the training model floats (it cuts away the robot's
base, which the head camera also sees), and no table plane is removed (there is none). The largest cluster is the
sample; the simulator's ground truth is never read.
"""
import dataclasses

import numpy as np

from ..head_camera import TRAINING_POSITION
from ..perception.config import PassthroughLimit, PipelineConfig
from ..perception.features import FeatureConfig, extract_features
from ..perception.pipeline import PerceptionPipeline

# half size of the box kept around TRAINING_POSITION: holds the largest object (snacks, 0.31 m diagonal) in any
# orientation, and leaves out the robot base (its top is at z 0.31, the box starts at 0.42)
TRAINING_REGION_HALF_M = 0.30


def training_pipeline_config(base: PipelineConfig, centre=None,
                             half_size_m=TRAINING_REGION_HALF_M) -> PipelineConfig:
    """The run-time config for a training cloud: same backend, voxel grid, outlier removal, clustering and stage
    order; the passthrough keeps a box around the training model instead of the table top, and no plane is ever
    taken as a table (min_inliers above any cloud's size). centre: where the model floats (default:
    TRAINING_POSITION)."""
    centre = TRAINING_POSITION if centre is None else centre
    box = tuple(PassthroughLimit(axis, float(c - half_size_m), float(c + half_size_m))
                for axis, c in zip("xyz", centre))
    order = tuple(base.filter_order)
    if "passthrough" not in order:  # the box must go first: it is what removes the robot base
        order = ("passthrough",) + order
    # the pipeline always runs RANSAC; its plane is never accepted here, so one iteration is enough
    plane = dataclasses.replace(base.plane, min_inliers=base.max_input_points + 1, max_iterations=1)
    return dataclasses.replace(base, passthrough=box, filter_order=order, plane=plane)


class SampleExtractor:
    """Training cloud -> largest cluster (what the classifier sees at run time) -> features."""

    def __init__(self, pipeline_config: PipelineConfig, feature_config: FeatureConfig, backend=None):
        self.pipeline_config = training_pipeline_config(pipeline_config)
        self.pipeline = PerceptionPipeline(self.pipeline_config, backend=backend)
        self.feature_config = feature_config

    @property
    def backend_name(self):
        return self.pipeline.backend.name

    def cluster(self, points):
        """(cluster (M,4) float32, None) or (None, why the cloud is no valid sample)."""
        points = np.asarray(points, dtype=np.float32)
        if points.size == 0:
            return None, "empty cloud"
        result = self.pipeline.run(points)
        if not result.clusters:
            return None, result.reason or "no cluster"
        return result.clusters[0], None

    def features(self, cluster):
        return extract_features(cluster, self.feature_config)


__all__ = ["SampleExtractor", "training_pipeline_config", "TRAINING_REGION_HALF_M"]
