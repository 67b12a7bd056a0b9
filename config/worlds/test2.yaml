# Test scene 2 of the RoboND pick-and-place project (world frame, metres, radians).
# Objects are dropped at these poses and settled with physics; fixtures are fixed.
name: test2
test_scene_num: 2
fixtures:
  - {name: table, model: table, position: [0.6, 0.0, 0.0]}
  - {name: side_table_left, model: side_table, position: [0.0, 0.7, 0.0], yaw: 1.57}
  - {name: side_table_right, model: side_table, position: [0.0, -0.7, 0.0], yaw: 1.57}
  # dropboxes stand on the side tables: z is an offset above the table's top
  - {name: dropbox_left, model: dropbox, position: [0.0, 0.71, 0.0], yaw: 1.57, on_top_of: side_table_left}
  - {name: dropbox_right, model: dropbox, position: [0.0, -0.71, 0.0], yaw: 1.57, on_top_of: side_table_right}
objects:
  - {name: biscuits, model: biscuits, position: [0.57, -0.246, 0.61], yaw: -0.82}
  - {name: soap, model: soap, position: [0.56, 0.0, 0.61], yaw: 0.0}
  - {name: book, model: book, position: [0.59, 0.28, 0.61], yaw: 0.0}
  - {name: soap2, model: soap2, position: [0.46, 0.225, 0.6125], yaw: 0.0}
  - {name: glue, model: glue, position: [0.634, 0.132, 0.6095], yaw: 0.0}
