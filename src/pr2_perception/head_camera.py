"""The PR2 head camera and the training spot in front of it: facts shared by the simulator, the synthetic frames
and the features (the normals face the sensor), kept in one place."""

# optical centre in the world frame with the robot at the origin facing +x, pitched down (reference.md)
HEAD_CAMERA_XYZ = (0.015, 0.022, 1.38)
HEAD_CAMERA_PITCH_RAD = 0.75
HEAD_CAMERA_HFOV_RAD = 1.5
# where feature capture holds a model, alone, in front of the camera: the middle of the table region
TRAINING_POSITION = (0.55, 0.0, 0.72)
