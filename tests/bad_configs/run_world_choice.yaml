# expect: run.world | got 'gazebo'
extends: default
run:
  world: gazebo
