# The paper's eight objects (Takamuku et al. 2006, Fig. 8), for the PyBullet world.
#
# Training objects (Fig. 8a-d) carry the caregiver's labels ball, box, cylinder,
# car. The new objects (Fig. 8e-h) behave like them but are coloured to keep the
# paper's difficulty: colour alone names at most one of them right.
#   - new_ball is blue and white, like the caps of new_cylinder (the paper: "the
#     new ball is more similar to the new cylinder captured from the cap side
#     than to the old ball"), and far from the red ball;
#   - new_car is yellow like the box;
#   - new_cylinder's side is red like the ball; new_box is magenta like the car.
# Colours avoid the carpet's green hue (70-170 degrees), which the perception
# takes for background. Sizes in metres, masses in kilograms.
#
# Materials: the floor's friction is 0.8; PyBullet multiplies the two
# coefficients (0.48 for these objects), so a box pushed at 1.5 m/s slides
# v^2 / (2 mu g) = 0.24 m. rolling_friction is a rolling-resistance coefficient:
# the world pushes back on a moving object with rolling_friction x weight
# (0.03 x g = 0.29 m/s^2), the same in every direction, so a ball or car rolling
# at 1.2-1.6 m/s goes 2-4 m. The cars' wheels turn on axles and roll more freely
# (0.02): a kicked car rolls about 2.7 m, a cylinder 1.7 m (tools/kick_states.py),
# so a car's roll is told from a cylinder's in every pose in which both roll
# (with 0.03 the car rolled 2.1 m, and its rolls in oblique poses were within
# DQ_threshold of the cylinder's).

objects:
  # ---------------------------------------------------------------- training (Fig. 8a-d)
  - name: ball
    label: ball
    role: training
    shape: sphere
    radius: 0.075
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.03
    colors: {body: [0.85, 0.12, 0.10]}

  - name: box
    label: box
    role: training
    shape: box
    length: 0.24
    width: 0.12
    height: 0.11
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.03
    colors: {body: [0.92, 0.72, 0.20]}

  - name: cylinder
    label: cylinder
    role: training
    shape: cylinder
    radius: 0.06
    length: 0.24
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.03
    colors: {side: [0.15, 0.25, 0.85], caps: [0.92, 0.92, 0.92]}

  - name: car
    label: car
    role: training
    shape: car
    length: 0.24
    width: 0.11
    height: 0.07
    wheel_radius: 0.035
    wheel_width: 0.02
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.02
    colors: {body: [0.75, 0.15, 0.65], wheels: [0.08, 0.08, 0.08]}

  # ---------------------------------------------------------------- new (Fig. 8e-h)
  - name: new_ball
    label: ball
    role: new
    shape: sphere
    radius: 0.065
    mass: 0.45
    friction: 0.6
    rolling_friction: 0.03
    colors: {body: [0.20, 0.35, 0.90]}
    stripes: {color: [0.95, 0.95, 0.95], count: 2, width: 0.02}

  - name: new_box
    label: box
    role: new
    shape: box
    length: 0.22
    width: 0.13
    height: 0.10
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.03
    colors: {body: [0.78, 0.18, 0.62]}

  - name: new_cylinder
    label: cylinder
    role: new
    shape: cylinder
    radius: 0.055
    length: 0.26
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.03
    colors: {side: [0.88, 0.14, 0.12], caps: [0.20, 0.35, 0.90]}
    stripes: {color: [0.95, 0.95, 0.95], count: 1, width: 0.02}

  - name: new_car
    label: car
    role: new
    shape: car
    length: 0.25
    width: 0.12
    height: 0.065
    wheel_radius: 0.034
    wheel_width: 0.022
    mass: 0.5
    friction: 0.6
    rolling_friction: 0.02
    colors: {body: [0.92, 0.74, 0.22], wheels: [0.08, 0.08, 0.08]}
