# One recognised object: its label and the points of its cluster (world frame).
string label
sensor_msgs/PointCloud2 cloud
