# An object set with two objects of the same name (used by duplicate_object_names.yaml).
objects:
  - {name: ball, label: ball, role: training, shape: sphere, radius: 0.075, mass: 0.5,
     friction: 0.6, rolling_friction: 0.03, colors: {body: [0.85, 0.12, 0.10]}}
  - {name: ball, label: box, role: training, shape: sphere, radius: 0.05, mass: 0.5,
     friction: 0.6, rolling_friction: 0.03, colors: {body: [0.92, 0.72, 0.20]}}
