"""From labelled clusters to motions, ROS-free and simulator-free: pick lists and dropboxes, the pick-and-place plan
and output_<n>.yaml, the result stabiliser, the collision map, grasp geometry and dropbox placement. Imports neither
pybullet nor the sim, evaluation or ros packages (test/unit/test_architecture.py)."""
