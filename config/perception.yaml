# Tabletop perception defaults (measured best on the noisy 640x480 tabletop frame; see README "Pipeline").
# Units are in the key names. Loaded by PipelineConfig.from_yaml and, under the node's ~ namespace, from rosparam.
backend: auto               # auto (python-pcl when importable, else Open3D) | pcl | open3d
# Cheap stages first so the neighbourhood searches run on few points: passthrough keeps the table top,
# the voxel grid (with a per-voxel point minimum) drops isolated noise, SOR (when enabled) cleans what is left.
filter_order: [passthrough, voxel_grid, outlier_removal]
passthrough:
  - {axis: z, min_m: 0.6, max_m: 1.1}
  - {axis: y, min_m: -0.5, max_m: 0.5}
voxel_grid:
  enabled: true
  leaf_size_m: 0.01
  min_points_per_voxel: 3
outlier_removal:            # off by default, measured: the voxel minimum above already removes the sensor noise
  enabled: false            # (no noise point reaches a cluster), while SOR also deletes small or half-hidden
  mean_k: 20                # objects (scene 3's glue behind the book: 10 voxels, all "outliers") and eats edges,
  std_dev_mul_thresh: 2.0   # pulling centroids off. Turn it on for sensors whose noise is dense.
plane:
  distance_threshold_m: 0.01
  max_iterations: 100
  max_ransac_points: 2000   # RANSAC on an even quarter of a 640x480 frame's voxels, then refitted to all of them
  min_inliers: 100
clustering:
  cluster_tolerance_m: 0.02
  min_cluster_size: 8       # scene 3's glue shows ~10 voxels over the book; noise never forms 8 (measured)
  max_cluster_size: 25000
max_input_points: 5000000
