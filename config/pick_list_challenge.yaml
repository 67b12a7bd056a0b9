# Pick list of the challenge world (config/worlds/challenge.yaml): all eight objects, each side's to the arm on
# that side. The course's challenge has no pick list; this one is ours.
object_list:
  - {name: biscuits, group: red}
  - {name: book, group: red}
  - {name: eraser, group: red}
  - {name: glue, group: red}
  - {name: snacks, group: green}
  - {name: soap, group: green}
  - {name: soap2, group: green}
  - {name: sticky_notes, group: green}
