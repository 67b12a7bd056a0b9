"""Training the classifier: the training-set file, how a training cloud becomes a sample, capture (through a cloud
source: sim.training_source in-process, ros.training_client over ROS) and fitting."""
