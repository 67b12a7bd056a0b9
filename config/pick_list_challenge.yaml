# Pick list of the challenge world (config/worlds/challenge.yaml): all eight objects. The course's challenge has no
# pick list; this one is ours. Each wing's objects go to the group whose arm and box are on the robot's free side
# when it faces that wing (config/dropbox_challenge.yaml): the left wing's green, the right wing's red.
object_list:
  - {name: biscuits, group: green}
  - {name: book, group: green}
  - {name: eraser, group: green}
  - {name: glue, group: green}
  - {name: snacks, group: red}
  - {name: soap, group: red}
  - {name: soap2, group: red}
  - {name: sticky_notes, group: red}
