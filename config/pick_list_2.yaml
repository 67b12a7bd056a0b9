# Pick list of test scene 2, loaded into /object_list by launch/pick_place_project.launch
object_list:
  - {name: biscuits, group: green}
  - {name: soap, group: green}
  - {name: book, group: red}
  - {name: soap2, group: red}
  - {name: glue, group: red}
