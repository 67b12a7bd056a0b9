# Test scene 1 of the RoboND pick-and-place project (world frame, metres, radians).
# Objects are dropped at these poses and settled with physics; fixtures are fixed.
name: test1
test_scene_num: 1
fixtures:
  # as in the course's test1.world: the side tables are the main table's model, turned; each dropbox stands on
  # one at model yaw 0 (the model's long side runs along x)
  - {name: table, model: table, position: [0.6, 0.0, 0.0]}
  - {name: side_table_left, model: table, position: [0.0, 0.7, 0.0], yaw: 1.57}
  - {name: side_table_right, model: table, position: [0.0, -0.7, 0.0], yaw: 1.57}
  - {name: dropbox_left, model: dropbox, position: [0.0, 0.71, 0.605]}
  - {name: dropbox_right, model: dropbox, position: [0.0, -0.71, 0.605]}
objects:
  - {name: biscuits, model: biscuits, position: [0.54, -0.24, 0.61], yaw: -0.8}
  - {name: soap, model: soap, position: [0.56, 0.0, 0.61], yaw: -1.35}
  - {name: soap2, model: soap2, position: [0.46, 0.22, 0.6125], yaw: 0.0}
