# Pick list of test scene 1, loaded into /object_list by launch/pick_place_project.launch
object_list:
  - {name: biscuits, group: green}
  - {name: soap, group: green}
  - {name: soap2, group: red}
