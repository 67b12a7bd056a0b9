"""Rigid transforms in pure numpy (no pybullet client needed): quaternions in pybullet's (x, y, z, w) order and
poses ((x, y, z), (qx, qy, qz, qw)). Shared by the model library (SDF link poses) and the grasp geometry."""
import numpy as np

IDENTITY_POSE = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def quat_from_rpy(roll, pitch, yaw):
    """SDF/URDF rpy (fixed axes X, then Y, then Z: R = Rz Ry Rx) -> (x, y, z, w), like pybullet's."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return (float(sr * cp * cy - cr * sp * sy), float(cr * sp * cy + sr * cp * sy),
            float(cr * cp * sy - sr * sp * cy), float(cr * cp * cy + sr * sp * sy))


def quat_matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def compose(a, b):
    """Pose b expressed in frame a -> pose in a's parent frame."""
    pos = np.asarray(a[0]) + quat_matrix(a[1]) @ np.asarray(b[0], float)
    return tuple(float(v) for v in pos), tuple(float(v) for v in quat_mul(a[1], b[1]))


def transform_points(pose, points):
    return np.asarray(points, float) @ quat_matrix(pose[1]).T + np.asarray(pose[0], float)
