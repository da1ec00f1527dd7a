# An object set with a negative size (used by object_negative_radius.yaml).
objects:
  - {name: ball, label: ball, role: training, shape: sphere, radius: -0.075, mass: 0.5,
     friction: 0.6, rolling_friction: 0.03, colors: {body: [0.85, 0.12, 0.10]}}
