"""The seed write-up's pcl_callback (../shared/seed/perception-writeup.txt), as written, for benchmarks only.

What makes it the seed's and not ours: the course helpers' per-point conversions (ros_to_pcl reads the message
with sensor_msgs.point_cloud2.read_points into a list; pcl_to_ros packs every point with struct; XYZRGB_to_XYZ and
the cluster colouring loop in Python), statistical outlier removal first on the whole cloud with the seed's k 3 and
0.00001 sigma, then voxel grid, the two passthroughs, RANSAC, Euclidean clustering 0.05 m / 10-2000 points, the six
stage clouds converted back to ROS messages, and per cluster: extract, pcl_to_ros, compute_color_histograms
(read_points loop, the course's matplotlib HSV per point), normals and compute_normal_histograms (read_points loop).

The geometric stages are the same code as ours (the library backend, the voxel grid, the clustering) and so are
the normals: PCL's NormalEstimation through python-pcl where it is installed (Debian 12), as the seed's
feature_extractor service computed them, else ours (get_normals); the service's ROS round trip per cluster is left
out, so the seed-style time is a lower bound. Its 192 histogram features get the 6 shape features appended so the
project's classifier can label the clusters; that costs microseconds.
"""
import io
import struct
import time

import matplotlib.colors
import numpy as np
from sensor_msgs import point_cloud2 as pc2
from sensor_msgs.msg import PointCloud2, PointField

from pr2_perception.perception.backends import get_backend
from pr2_perception.perception.clustering import euclidean_clusters
from pr2_perception.perception.features import compute_shape_features, get_normals
from pr2_perception.perception.voxels import voxel_grid

try:
    import pcl
except ImportError:  # Debian 13: numpy arrays stand in for the PCL clouds
    pcl = None


def ros_to_pcl(msg):
    points_list = []
    for data in pc2.read_points(msg, skip_nans=True):
        points_list.append([data[0], data[1], data[2], data[3]])
    if pcl is None:
        return np.array(points_list, dtype=np.float32).reshape(-1, 4)
    cloud = pcl.PointCloud_PointXYZRGB()
    cloud.from_list(points_list)   # the course helper's PCL cloud (from_list keeps colours; from_array does not)
    return np.array(points_list, dtype=np.float32).reshape(-1, 4)


def pcl_to_ros(points):
    fields = [PointField("x", 0, PointField.FLOAT32, 1), PointField("y", 4, PointField.FLOAT32, 1),
              PointField("z", 8, PointField.FLOAT32, 1), PointField("rgb", 16, PointField.FLOAT32, 1)]
    buffer = []
    for x, y, z, rgb in points:
        pack = struct.unpack(">l", struct.pack(">f", rgb))[0] & 0xFFFFFFFF
        r, g, b = (pack & 0x00FF0000) >> 16, (pack & 0x0000FF00) >> 8, pack & 0x000000FF
        buffer.append(struct.pack("ffffBBBBIII", x, y, z, 1.0, b, g, r, 0, 0, 0, 0))
    return PointCloud2(height=1, width=len(points), fields=fields, is_bigendian=False, point_step=32,
                       row_step=32 * len(points), is_dense=False, data=b"".join(buffer))


def get_seed_normals(points):
    """The seed's get_normals minus its ROS service call: PCL's NormalEstimation, radius 0.03, towards the camera."""
    camera = np.array([0.015, 0.022, 1.38], dtype=np.float32)
    if pcl is None:
        return get_normals(points, radius_m=0.03, viewpoint=camera)
    xyz = np.ascontiguousarray(points[:, :3], dtype=np.float32)
    estimation = pcl.PointCloud(xyz).make_NormalEstimation()
    estimation.set_RadiusSearch(0.03)
    normals = estimation.compute().to_array()[:, :3]
    normals[np.einsum("ij,ij->i", normals, camera - xyz) < 0] *= -1   # python-pcl has no setViewPoint
    return normals


def float_to_rgb(value):
    pack = struct.unpack(">l", struct.pack(">f", value))[0] & 0xFFFFFFFF
    return [(pack & 0x00FF0000) >> 16, (pack & 0x0000FF00) >> 8, pack & 0x000000FF]


def rgb_to_hsv(rgb_list):
    """The course helper's: one matplotlib call per point."""
    rgb_normalized = [1.0 * rgb_list[0] / 255, 1.0 * rgb_list[1] / 255, 1.0 * rgb_list[2] / 255]
    return matplotlib.colors.rgb_to_hsv([[rgb_normalized]])[0][0]


def compute_color_histograms(cloud, using_hsv=True):
    colours = []
    for point in pc2.read_points(cloud, skip_nans=True):
        rgb = float_to_rgb(point[3])
        colours.append(rgb_to_hsv(rgb) * 255 if using_hsv else rgb)
    channels = [[c[k] for c in colours] for k in range(3)]
    hists = [np.histogram(ch, bins=32, range=(0, 256))[0] for ch in channels]
    features = np.concatenate(hists).astype(np.float64)
    return features / np.sum(features)


def compute_normal_histograms(normals):
    xs, ys, zs = [], [], []
    for n in normals:
        if not np.isnan(n).any():
            xs.append(n[0])
            ys.append(n[1])
            zs.append(n[2])
    hists = [np.histogram(v, bins=32, range=(-1, 1))[0] for v in (xs, ys, zs)]
    features = np.concatenate(hists).astype(np.float64)
    return features / np.sum(features)


class SeedStylePipeline:
    def __init__(self, classifier, backend="auto"):
        self.classifier = classifier
        self.backend = get_backend(backend)

    def callback(self, msg):
        started = time.perf_counter()
        b = self.backend
        cloud = ros_to_pcl(msg)
        cloud = cloud[b.statistical_outlier_mask(cloud, 3, 0.00001)]
        noise_filtered = cloud
        voxels = voxel_grid(cloud, 0.01)
        member = np.empty(len(voxels.centroids), dtype=np.int64)
        member[voxels.point_voxel] = np.arange(len(cloud))
        cloud = np.column_stack([voxels.centroids, cloud[member, 3]]).astype(np.float32)
        downsampled = cloud
        for axis, lo, hi in (("z", 0.6, 1.1), ("y", -0.5, 0.5)):
            values = cloud[:, "xyz".index(axis)]
            cloud = cloud[(values >= lo) & (values <= hi)]
        passthrough = cloud
        _, inliers = b.segment_plane(cloud, 0.01, 50)
        is_table = np.zeros(len(cloud), dtype=bool)
        is_table[inliers] = True
        table, objects = cloud[is_table], cloud[~is_table]
        white = np.array([[p[0], p[1], p[2]] for p in objects], dtype=np.float32).reshape(-1, 3)  # XYZRGB_to_XYZ
        clusters = euclidean_clusters(white, 0.05, 10, 2000)
        coloured = []
        for j, indices in enumerate(clusters):
            for i in indices:
                coloured.append([white[i][0], white[i][1], white[i][2], float(j)])
        for stage in (noise_filtered, downsampled, passthrough, objects, table, np.array(coloured).reshape(-1, 4)):
            pcl_to_ros(stage).serialize(io.BytesIO())   # published: rospy serialises in publish()
        labels = []
        for indices in clusters:
            pcl_cluster = objects[indices]
            ros_cluster = pcl_to_ros(pcl_cluster)
            chists = compute_color_histograms(ros_cluster, using_hsv=True)
            normals = get_seed_normals(ros_to_pcl(ros_cluster))
            nhists = compute_normal_histograms(normals)
            feature = np.concatenate([chists, nhists, compute_shape_features(pcl_cluster)])
            labels.append(str(self.classifier.predict(feature[None, :])[0]))
        return labels, time.perf_counter() - started
