"""Pictures of the world: PNGs from the head camera or from above (render_scene, pick-and-place reports)."""
from ..atomic import atomic_write_png
from .camera import RgbdCamera
from .camera_config import CameraConfig

# an overhead view that shows the table and both dropboxes (for pictures after pick and place)
OVERHEAD_POSITION = (0.25, 0.0, 2.6)
OVERHEAD_CAMERA = CameraConfig(width=640, height=480, hfov_rad=1.3, noise=False, max_depth_m=4.5)


def render_overhead(sim, path):
    """Write a PNG of the scene seen from above (table, dropboxes and what is in them)."""
    import pybullet as p
    orientation = p.getQuaternionFromEuler([0.0, 1.5707, 0.0])  # +x forward rotated to look straight down
    frame = RgbdCamera(OVERHEAD_CAMERA).render(sim.client, OVERHEAD_POSITION, orientation)
    return atomic_write_png(path, frame.rgb)
