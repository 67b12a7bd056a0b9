"""ROS node classes: they read params once into typed config, own the publishers/subscribers, and translate
messages at one boundary (pr2_perception.cloud). The algorithms live in the ROS-free modules above."""
