# The seed write-up's values and stage order (noise filter first, on the full cloud), for comparison.
backend: auto
filter_order: [outlier_removal, voxel_grid, passthrough]
outlier_removal:
  enabled: true
  mean_k: 3
  std_dev_mul_thresh: 0.00001
voxel_grid:
  enabled: true
  leaf_size_m: 0.01
  min_points_per_voxel: 1
passthrough:
  - {axis: z, min_m: 0.6, max_m: 1.1}
  - {axis: y, min_m: -0.5, max_m: 0.5}
plane:
  distance_threshold_m: 0.01
  max_iterations: 100
  min_inliers: 100
clustering:
  cluster_tolerance_m: 0.05
  min_cluster_size: 10
  max_cluster_size: 2000
