# Pick list of test scene 3, loaded into /object_list by launch/pick_place_project.launch
object_list:
  - {name: sticky_notes, group: red}
  - {name: book, group: red}
  - {name: snacks, group: green}
  - {name: biscuits, group: green}
  - {name: eraser, group: red}
  - {name: soap2, group: green}
  - {name: soap, group: green}
  - {name: glue, group: red}
