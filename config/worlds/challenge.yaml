# The course's optional challenge world (challenge.world; ../shared/reference.md): one two-tier table wrapping
# round the robot, four objects on each side on both tiers, none in front, so the robot must turn to see them.
# The course's world has no dropboxes; ours stand in front of the robot, on the course's table model, where an arm
# reaches them with the robot turned to either side: facing the left wing (+90 deg) the robot's right is world +x,
# facing the right wing (-90 deg) its left is. Each box is centred 0.3 m ahead of the turned robot (so the two do
# not overlap) and 0.62-0.92 m to its side (the course's boxes: 0.56-0.86), long side along the heading.
name: challenge
test_scene_num: 4
fixtures:
  - {name: twin_table, model: twin_table, position: [0.6, 0.0, 0.0], yaw: 3.14159}
  - {name: box_table, model: table, position: [0.88, 0.0, 0.0]}
  - {name: dropbox_green, model: dropbox, position: [0.77, 0.3, 0.605], yaw: 1.5708}
  - {name: dropbox_red, model: dropbox, position: [0.77, -0.3, 0.605], yaw: 1.5708}
objects:
  - {name: biscuits, model: biscuits, position: [-0.354, 0.779, 0.550]}
  - {name: book, model: book, position: [-0.032, 0.709, 0.550]}
  - {name: eraser, model: eraser, position: [-0.212, 0.558, 0.555]}
  - {name: glue, model: glue, position: [-0.286, 0.876, 0.824]}
  - {name: snacks, model: snacks, position: [-0.096, -0.666, 0.548]}
  - {name: soap, model: soap, position: [0.108, -0.948, 0.825]}
  - {name: soap2, model: soap2, position: [-0.293, -0.628, 0.552]}
  - {name: sticky_notes, model: sticky_notes, position: [-0.222, -0.973, 0.825]}
