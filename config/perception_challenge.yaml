# The challenge world (config/worlds/challenge.yaml): config/perception.yaml but for a two-tier table seen from the
# robot turned to each side. The crop is in the heading's frame (x ahead of the robot, run_challenge turns each
# cloud into it), from below the lower tier (z 0.55) to above what stands on the upper one (0.825), and the
# biggest planes are removed in turn: the lower tier, the upper one (see README "The challenge world").
# Units are in the key names. Loaded by PipelineConfig.from_yaml and, under the node's ~ namespace, from rosparam.
backend: auto               # auto (python-pcl when importable, else Open3D) | pcl | open3d
# Cheap stages first so the neighbourhood searches run on few points: passthrough keeps the table top,
# the voxel grid (with a per-voxel point minimum) drops isolated noise, SOR (when enabled) cleans what is left.
filter_order: [passthrough, voxel_grid, outlier_removal]
passthrough:
  - {axis: z, min_m: 0.53, max_m: 1.1}
  - {axis: x, min_m: 0.3, max_m: 1.4}
  - {axis: y, min_m: -0.6, max_m: 0.6}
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
  min_inliers: 100
  max_planes: 3
clustering:
  cluster_tolerance_m: 0.02
  min_cluster_size: 8       # scene 3's glue shows ~10 voxels over the book; noise never forms 8 (measured)
  max_cluster_size: 25000
max_input_points: 5000000
