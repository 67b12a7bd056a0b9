"""The run-time perception path, ROS-free: cloud conversions, the pipeline config, the backends (python-pcl,
Open3D), the pipeline (filters, table plane, clusters), features, the classifier and its model file, recognition.
Imports neither rospy nor pybullet, nor the sim, evaluation or ros packages (test/unit/test_architecture.py)."""
