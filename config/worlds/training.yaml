# The training world: no tables or objects; feature capture spawns one model at a time in front of the camera.
name: training
fixtures: []
objects: []
