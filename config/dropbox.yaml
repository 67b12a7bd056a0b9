# Dropboxes, loaded into /dropbox: red items go to the left box (left arm), green to the right box (right arm).
dropbox:
  - {name: left, group: red, position: [0, 0.71, 0.605]}
  - {name: right, group: green, position: [0, -0.71, 0.605]}
