<launch>
  <!-- Debian's pcl_ros nodelets, all in ONE nodelet manager (intra-process: shared_ptr hand-off between stages):
       VoxelGrid (1 cm, y -0.5..0.5) -> PassThrough (z 0.6..1.1) -> SACSegmentation (plane, 1 cm, RANSAC)
       -> ExtractIndices (negative: the non-plane points) -> EuclideanClusterExtraction (2 cm, 8..25000).
       Started by bench/pclros_bench.py; by hand (after building this package, see that script):
         roslaunch pclros_bench chain.launch input:=/pr2/world/points
       Every pcl_ros nodelet is lazy: it subscribes to its input only once its output has a subscriber, so
       subscribe to /clusters/output first. -->
  <arg name="input" default="/bench/cloud_in"/>
  <arg name="manager" default="pcl_manager"/>
  <arg name="threads" default="4"/>            <!-- nodelet manager worker threads -->
  <arg name="max_iterations" default="100"/>   <!-- RANSAC, as config/perception.yaml -->
  <!-- VoxelGrid keeps voxels with at least this many points; pcl_ros' default is 1 (config/perception.yaml: 3) -->
  <arg name="min_points_per_voxel" default="1"/>
  <arg name="probe" default="true"/>
  <!-- ExactTime (default) pairs cloud and inliers only if the input stamps are whole microseconds: SACSegmentation
       goes through pcl::PointCloud, whose stamp is in us (perception_pcl #115). The bench rounds its stamps. -->
  <arg name="approximate_sync" default="false"/>

  <!-- the manager's console (and the pcl_ros DEBUG lines the bench times stages from) goes to roslaunch's stdout -->
  <node pkg="nodelet" type="nodelet" name="$(arg manager)" args="manager" output="screen">
    <param name="num_worker_threads" value="$(arg threads)"/>
  </node>

  <!-- 1. VoxelGrid 1 cm. Its built-in field filter does the y crop (NOTE: that filter's default is z in [0, 1],
       which would silently drop everything above 1 m). -->
  <node pkg="nodelet" type="nodelet" name="voxel_grid" args="load pcl/VoxelGrid $(arg manager)" output="log">
    <remap from="~input" to="$(arg input)"/>
    <param name="min_points_per_voxel" value="$(arg min_points_per_voxel)"/>
    <rosparam>
      leaf_size: 0.01
      filter_field_name: y
      filter_limit_min: -0.5
      filter_limit_max: 0.5
      filter_limit_negative: false
    </rosparam>
  </node>

  <!-- 2. PassThrough z 0.6..1.1 (one field per PassThrough; y is done by VoxelGrid above) -->
  <node pkg="nodelet" type="nodelet" name="passthrough" args="load pcl/PassThrough $(arg manager)" output="log">
    <remap from="~input" to="/voxel_grid/output"/>
    <rosparam>
      filter_field_name: z
      filter_limit_min: 0.6
      filter_limit_max: 1.1
      filter_limit_negative: false
    </rosparam>
  </node>

  <!-- 3. SACSegmentation: ~inliers (pcl_msgs/PointIndices) and ~model (pcl_msgs/ModelCoefficients).
       model_type 0 = SACMODEL_PLANE, method_type 0 = SAC_RANSAC; model_type and distance_threshold are mandatory. -->
  <node pkg="nodelet" type="nodelet" name="planar_segmentation" args="load pcl/SACSegmentation $(arg manager)"
        output="log">
    <remap from="~input" to="/passthrough/output"/>
    <param name="max_iterations" value="$(arg max_iterations)"/>
    <rosparam>
      model_type: 0
      method_type: 0
      distance_threshold: 0.01
      optimize_coefficients: true
    </rosparam>
  </node>

  <!-- 4. ExtractIndices negative: the points off the plane. ~input and ~indices are paired by an ExactTime
       synchronizer (SACSegmentation copies the cloud's header into its inliers). -->
  <node pkg="nodelet" type="nodelet" name="extract_objects" args="load pcl/ExtractIndices $(arg manager)"
        output="log">
    <remap from="~input" to="/passthrough/output"/>
    <remap from="~indices" to="/planar_segmentation/inliers"/>
    <param name="approximate_sync" value="$(arg approximate_sync)"/>
    <rosparam>
      negative: true
    </rosparam>
  </node>

  <!-- 5. EuclideanClusterExtraction: cluster_tolerance and spatial_locator are mandatory (spatial_locator is read,
       not used). Publishes ONE PointCloud2 per cluster on ~output (x y z only), cluster i stamped input + i ms.
       max_queue_size: pcl_ros advertises ~output with a queue of 3 (default), so a burst of more clusters than that
       loses the oldest now and then ("5 of 7 output messages" in the bench); 100 keeps them all. -->
  <node pkg="nodelet" type="nodelet" name="clusters" args="load pcl/EuclideanClusterExtraction $(arg manager)"
        output="log">
    <remap from="~input" to="/extract_objects/output"/>
    <rosparam>
      max_queue_size: 100
      cluster_tolerance: 0.02
      spatial_locator: 0
      cluster_min_size: 8
      cluster_max_size: 25000
    </rosparam>
  </node>

  <!-- Transport floor (lazy, idle unless /probe/output has a subscriber): a PassThrough that keeps no point, so
       cloud in -> empty cloud out is rospy serialization + loopback TCP + roscpp deserialization + one pass over
       the points + a tiny reply. -->
  <node if="$(arg probe)" pkg="nodelet" type="nodelet" name="probe" args="load pcl/PassThrough $(arg manager)"
        output="log">
    <remap from="~input" to="/bench/probe_in"/>
    <rosparam>
      filter_field_name: z
      filter_limit_min: 100.0
      filter_limit_max: 101.0
    </rosparam>
  </node>
</launch>
