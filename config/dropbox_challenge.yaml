# Dropboxes of the challenge world (config/worlds/challenge.yaml stands them in front of the robot: the course's
# challenge has none). The group still decides the arm, as in the course (red: left arm, green: right arm): facing
# the left wing the right arm reaches the green box, facing the right wing the left arm reaches the red one.
dropbox:
  - {name: red, group: red, position: [0.77, -0.3, 0.605]}
  - {name: green, group: green, position: [0.77, 0.3, 0.605]}
