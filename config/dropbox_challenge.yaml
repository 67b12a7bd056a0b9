# Dropboxes of the challenge world: the course's challenge has none, and its table wraps round the robot where the
# side tables stand in the other worlds, so these place poses are in front of the robot, within both arms' reach.
dropbox:
  - {name: left, group: red, position: [0.55, 0.25, 0.7]}
  - {name: right, group: green, position: [0.55, -0.25, 0.7]}
