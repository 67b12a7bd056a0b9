# Test scene 3 of the RoboND pick-and-place project (world frame, metres, radians).
# Objects are dropped at these poses and settled with physics; fixtures are fixed.
name: test3
test_scene_num: 3
fixtures:
  # as in the course's test3.world: the side tables are the main table's model, turned; each dropbox stands on
  # one at model yaw 0 (the model's long side runs along x)
  - {name: table, model: table, position: [0.6, 0.0, 0.0]}
  - {name: side_table_left, model: table, position: [0.0, 0.7, 0.0], yaw: 1.57}
  - {name: side_table_right, model: table, position: [0.0, -0.7, 0.0], yaw: 1.57}
  - {name: dropbox_left, model: dropbox, position: [0.0, 0.71, 0.605]}
  - {name: dropbox_right, model: dropbox, position: [0.0, -0.71, 0.605]}
objects:
  - {name: sticky_notes, model: sticky_notes, position: [0.45, 0.22, 0.61], yaw: 0.0}
  - {name: book, model: book, position: [0.5, 0.08, 0.61], yaw: -1.76}
  - {name: snacks, model: snacks, position: [0.4176, -0.3612, 0.61], yaw: 0.0, roll: 0.016, pitch: -0.028}
  - {name: biscuits, model: biscuits, position: [0.59, -0.23, 0.61], yaw: 0.0}
  - {name: eraser, model: eraser, position: [0.6, 0.2655, 0.615], yaw: 0.0}
  - {name: soap2, model: soap2, position: [0.46, -0.05, 0.6125], yaw: -1.57}
  - {name: soap, model: soap, position: [0.68, 0.0, 0.61], yaw: 0.1}
  - {name: glue, model: glue, position: [0.62, 0.13, 0.6095], yaw: 0.0}
