"""Training clouds from a pybullet Simulator in this process (feature_capture --in-process): the sensor_stick
counterpart of the pr2_sim node's training services (ros/training_client.py is the other source)."""
from typing import Optional

from .camera_config import CameraConfig
from .models import ModelError, ModelLibrary
from .world import Simulator


def check_models(models, models_dirs=(), library=None):
    """Raise ModelError naming the first model in no model library."""
    library = library or ModelLibrary(list(models_dirs))
    known = library.names()
    missing = [m for m in models if m not in known]
    if missing:
        raise ModelError(f"unknown model {missing[0]!r}; available: {', '.join(known)}")


class InProcessSource:
    """Clouds from a Simulator in this process: the training world (no floor, no scene). A cloud source has
    name, check_models(models), capture(model, rng) -> (N,4) points, end_model() and close()."""
    name = "in-process"

    def __init__(self, models_dirs=(), camera: Optional[CameraConfig] = None):
        self.sim = Simulator(models_dirs=list(models_dirs), camera=camera or CameraConfig(), floor=False)

    def check_models(self, models):
        check_models(models, library=self.sim.library)

    def capture(self, model, rng):
        self.sim.rng = rng  # the sensor noise of this attempt comes from its own generator too
        self.sim.spawn_model(model, rng=rng)
        return self.sim.capture_sample().points

    def end_model(self):
        self.sim.delete_model()

    def close(self):
        self.sim.close()
