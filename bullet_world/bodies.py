"""Building the scene's bodies in one PyBullet client: floor, objects (Fig. 8), robot (Fig. 7).

Every function takes the physics client id and passes it to every PyBullet call,
so that several worlds (the training world, a test-image renderer) can live in
one process without touching each other.

Frames: world z up; a body's long axis is its local ``x`` (box, car) or its
local ``z`` (cylinder, whose collision shape is a true ``GEOM_CYLINDER`` about z:
a rotated collision frame would turn it into a compound shape whose inertia
Bullet approximates by a bounding box). :class:`ObjectBody` records which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from bullet_world.config import WorldConfig
from bullet_world.object_set import ObjectSpec

__all__ = ["ObjectBody", "RobotBody", "build_floor", "floor_quad", "build_object", "build_robot",
           "quat_from_yaw", "quat_multiply", "rotate", "yaw_of"]

_Z_TO_X = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))   # +90 deg about y
_Z_TO_Y = (-math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))  # -90 deg about x
_NO_SPECULAR = [0.0, 0.0, 0.0]

#: Colour of the robot's parts: a darker carpet green, so that the perception
#: (which takes green for background) never mistakes a glimpse of the robot for an object.
ROBOT_COLOR = (0.10, 0.42, 0.16)

# Robot geometry, robot frame (x forward, y left, z up), metres.
BASE_HALF = (0.15, 0.15, 0.04)
BASE_Z = 0.05               # base centre height: the base floats 1 cm above the floor
ARM_LENGTH = 0.085          # = ARM_PIVOT_Y: the tips meet on the centre line at rest
ARM_HALF_THICKNESS = 0.01
ARM_HALF_HEIGHT = 0.03
ARM_Z = 0.055               # arm centre height: the objects' centres are 0.05-0.075 high
ARM_PIVOT_X = BASE_HALF[0] + ARM_HALF_THICKNESS + 0.003
ARM_PIVOT_Y = 0.085
ARM_MASS = 0.15
ARM_FRICTION = 0.5
FINGER_RADIUS = 0.012       # the striking finger at each arm's tip (a vertical cylinder)
#: Lateral friction of a car's tyres (rubber; the body keeps the spec's friction): a
#: kick's sideways component skids against it, its along-axis component rolls.
WHEEL_FRICTION = 1.2


# --------------------------------------------------------------------------- quaternions

def quat_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Rotation by ``yaw`` radians about world z, as PyBullet's ``(x, y, z, w)``."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def quat_multiply(a, b) -> tuple[float, float, float, float]:
    """Hamilton product ``a * b`` (apply ``b`` first), ``(x, y, z, w)`` order."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def rotate(q, v) -> np.ndarray:
    """Vector ``v`` rotated by quaternion ``q``."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=np.float64)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def yaw_of(q) -> float:
    """Heading (radians) of a rotation's local x axis projected on the floor."""
    x_axis = rotate(q, (1.0, 0.0, 0.0))
    return math.atan2(x_axis[1], x_axis[0])


# --------------------------------------------------------------------------- floor

def floor_quad(half: float, rgba, *, client: int) -> int:
    """A visual shape: the upward square ``|x|, |y| <= half`` of the plane z = 0 as one
    quad (two triangles) of colour ``rgba``, without specular; returns its id."""
    return p.createVisualShape(p.GEOM_MESH,
                               vertices=[[-half, -half, 0], [half, -half, 0],
                                         [half, half, 0], [-half, half, 0]],
                               indices=[0, 1, 2, 0, 2, 3], normals=[[0, 0, 1]] * 4,
                               uvs=[[0, 0], [1, 0], [1, 1], [0, 1]], rgbaColor=list(rgba),
                               specularColor=_NO_SPECULAR, physicsClientId=client)


def build_floor(config: WorldConfig, *, client: int) -> int:
    """The floor: an infinite collision plane; returns the body id.

    The renderer does not draw it: the camera composes the floor into every frame, in
    the carpet's colour, over the square of side ``floor_size_m``
    (:func:`bullet_world.camera.compose_floor`), so that whatever the camera sees
    around the object is background; the 3 m carpet is a rule of the world (an
    object beyond it is lost), not something drawn. Its visual shape is a quad
    of alpha 0, which the renderer skips (a body without one would be drawn as a
    checkered plane).
    """
    collision = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    visual = floor_quad(config.floor_size_m / 2, [*config.carpet_color, 0.0], client=client)
    floor = p.createMultiBody(0, collision, visual, [0, 0, 0], physicsClientId=client)
    p.changeDynamics(floor, -1, lateralFriction=config.carpet_friction, restitution=0.0,
                     physicsClientId=client)
    return floor


# --------------------------------------------------------------------------- objects

@dataclass(frozen=True)
class ObjectBody:
    """An object placed in a client.

    Attributes:
        body: PyBullet body id.
        spec: what it is.
        local_axis: its long axis in its own frame (``None`` for a sphere).
        wheel_joints: the car's free-rolling wheel joints (empty otherwise).

    Bullet's rolling friction is left at 0 (it is anisotropic, see
    :func:`bullet_world.world._resist`); the spec's
    ``rolling_friction`` is applied by the world as a rolling-resistance force.
    """

    body: int
    spec: ObjectSpec
    local_axis: tuple[float, float, float] | None
    wheel_joints: tuple[int, ...] = ()

    @property
    def total_mass(self) -> float:
        """Mass of all its links, kilograms."""
        return self.spec.mass


def _rest_height(spec: ObjectSpec) -> float:
    s = spec.sizes
    if spec.shape in ("sphere", "cylinder"):
        return s["radius"]
    if spec.shape == "box":
        return s["height"] / 2
    return 0.5 * s["wheel_radius"] + s["height"] / 2  # car: body centre


def _stripe_offsets(count: int, span: float) -> list[float]:
    """``count`` stripe centres spread evenly over ``(-span/2, span/2)``."""
    return [span * ((k + 1) / (count + 1) - 0.5) for k in range(count)]


def _visual_array(shapes: list[dict], *, client: int) -> tuple[int, list[tuple]]:
    """One visual shape made of parts; returns its id and the colour of each part."""
    kwargs = dict(shapeTypes=[s["type"] for s in shapes],
                  radii=[s.get("radius", 0.0) for s in shapes],
                  halfExtents=[s.get("half", [0.0, 0.0, 0.0]) for s in shapes],
                  lengths=[s.get("length", 0.0) for s in shapes],
                  visualFramePositions=[s.get("pos", [0.0, 0.0, 0.0]) for s in shapes],
                  visualFrameOrientations=[s.get("orn", [0.0, 0.0, 0.0, 1.0]) for s in shapes])
    return p.createVisualShapeArray(**kwargs, physicsClientId=client), [s["color"] for s in shapes]


def _object_visuals(spec: ObjectSpec) -> list[dict]:
    """The parts of an object's main body: each a primitive with its colour."""
    s, c, st = spec.sizes, spec.colors, spec.stripes
    parts: list[dict] = []
    if spec.shape == "sphere":
        r = s["radius"]
        parts.append(dict(type=p.GEOM_SPHERE, radius=r, color=c["body"]))
        if st:
            # bands around the local x axis: short cylinders just proud of the sphere
            for x in _stripe_offsets(st["count"], 1.6 * r):
                band = math.sqrt(max(r * r - x * x, 1e-6)) + 0.002
                parts.append(dict(type=p.GEOM_CYLINDER, radius=band, length=st["width"],
                                  pos=[x, 0, 0], orn=_Z_TO_X, color=st["color"]))
    elif spec.shape == "box":
        half = [s["length"] / 2, s["width"] / 2, s["height"] / 2]
        parts.append(dict(type=p.GEOM_BOX, half=half, color=c["body"]))
        if st:
            for x in _stripe_offsets(st["count"], s["length"]):
                parts.append(dict(type=p.GEOM_BOX, half=[st["width"] / 2, half[1] + 0.001,
                                                         half[2] + 0.001],
                                  pos=[x, 0, 0], color=st["color"]))
    elif spec.shape == "cylinder":
        r, length = s["radius"], s["length"]
        parts.append(dict(type=p.GEOM_CYLINDER, radius=r, length=length, color=c["side"]))
        for sign in (1.0, -1.0):
            parts.append(dict(type=p.GEOM_CYLINDER, radius=r, length=0.003,
                              pos=[0, 0, sign * (length / 2 + 0.0015)], color=c["caps"]))
        if st:
            for z in _stripe_offsets(st["count"], length):
                parts.append(dict(type=p.GEOM_CYLINDER, radius=r + 0.002, length=st["width"],
                                  pos=[0, 0, z], color=st["color"]))
    else:  # car body
        half = [s["length"] / 2, s["width"] / 2, s["height"] / 2]
        parts.append(dict(type=p.GEOM_BOX, half=half, color=c["body"]))
        if st:
            # racing stripes along the top of the body
            for y in _stripe_offsets(st["count"], s["width"]):
                parts.append(dict(type=p.GEOM_BOX, half=[half[0] * 0.98, st["width"] / 2, 0.001],
                                  pos=[0, y, half[2] + 0.001], color=st["color"]))
    return parts


def build_object(spec: ObjectSpec, x: float, y: float, yaw: float, *, client: int) -> ObjectBody:
    """Create ``spec`` resting on the floor at ``(x, y)``, long axis at heading ``yaw``.

    Args:
        spec: the object.
        x, y: position of its centre on the floor, metres.
        yaw: heading of its long axis, radians (any value for a sphere).
        client: PyBullet physics client id.
    """
    s = spec.sizes
    yaw_q = quat_from_yaw(yaw)
    z = _rest_height(spec) + 0.0005
    local_axis: tuple[float, float, float] | None = (1.0, 0.0, 0.0)
    if spec.shape == "sphere":
        collision = p.createCollisionShape(p.GEOM_SPHERE, radius=s["radius"],
                                           physicsClientId=client)
        orientation = yaw_q
        local_axis = None
    elif spec.shape == "box":
        collision = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[s["length"] / 2, s["width"] / 2, s["height"] / 2],
            physicsClientId=client)
        orientation = yaw_q
    elif spec.shape == "cylinder":
        collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=s["radius"],
                                           height=s["length"], physicsClientId=client)
        orientation = quat_multiply(yaw_q, _Z_TO_X)  # lying: its z axis along the heading
        local_axis = (0.0, 0.0, 1.0)
    else:
        collision = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[s["length"] / 2, s["width"] / 2, s["height"] / 2],
            physicsClientId=client)
        orientation = yaw_q
    visual, colors = _visual_array(_object_visuals(spec), client=client)

    wheel_joints: tuple[int, ...] = ()
    if spec.shape != "car":
        body = p.createMultiBody(spec.mass, collision, visual, [x, y, z], orientation,
                                 physicsClientId=client)
    else:
        r_w, w_w = s["wheel_radius"], s["wheel_width"]
        wheel_mass = min(0.05 * spec.mass, 0.05)
        wheel_collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=r_w, height=w_w,
                                                 physicsClientId=client)
        wheel_visual = p.createVisualShape(p.GEOM_CYLINDER, radius=r_w, length=w_w,
                                           rgbaColor=[*spec.colors["wheels"], 1.0],
                                           specularColor=_NO_SPECULAR, physicsClientId=client)
        dx = s["wheelbase"] / 2
        dy = s["track"] / 2
        dz = r_w - _rest_height(spec)
        positions = [[dx, dy, dz], [dx, -dy, dz], [-dx, dy, dz], [-dx, -dy, dz]]
        body = p.createMultiBody(
            spec.mass - 4 * wheel_mass, collision, visual, [x, y, z], orientation,
            linkMasses=[wheel_mass] * 4, linkCollisionShapeIndices=[wheel_collision] * 4,
            linkVisualShapeIndices=[wheel_visual] * 4, linkPositions=positions,
            linkOrientations=[_Z_TO_Y] * 4, linkInertialFramePositions=[[0, 0, 0]] * 4,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4, linkParentIndices=[0] * 4,
            linkJointTypes=[p.JOINT_REVOLUTE] * 4, linkJointAxis=[[0, 0, 1]] * 4,
            physicsClientId=client)
        wheel_joints = (0, 1, 2, 3)
        for j in wheel_joints:
            # free-rolling: switch off the default joint motor
            p.setJointMotorControl2(body, j, p.VELOCITY_CONTROL, targetVelocity=0, force=0,
                                    physicsClientId=client)
    for i, color in enumerate(colors):
        p.changeVisualShape(body, -1, shapeIndex=i, rgbaColor=[*color, 1.0],
                            specularColor=_NO_SPECULAR, physicsClientId=client)
    for link in (-1, *wheel_joints):
        friction = spec.friction if link < 0 or WHEEL_FRICTION is None else WHEEL_FRICTION
        p.changeDynamics(body, link, lateralFriction=friction, rollingFriction=0.0,
                         spinningFriction=spec.spinning_friction, restitution=0.0,
                         physicsClientId=client)
    return ObjectBody(body=body, spec=spec, local_axis=local_axis, wheel_joints=wheel_joints)


# --------------------------------------------------------------------------- robot

@dataclass(frozen=True)
class RobotBody:
    """The robot in a client: a floating base driven by a fixed constraint, two kicker arms.

    Attributes:
        body: PyBullet body id (base = link -1, arms = joints 0 (left) and 1 (right)).
        constraint: id of the fixed constraint that drives the base.
        arm_joints: ``(left, right)``; both swing forward for positive angles.
    """

    body: int
    constraint: int
    arm_joints: tuple[int, int] = (0, 1)


def build_robot(config: WorldConfig, x: float, y: float, yaw: float, *, floor: int,
                client: int) -> RobotBody:
    """Create the robot at ``(x, y)`` facing ``yaw`` (radians).

    The base is a dynamic body held and moved by a fixed constraint whose force
    is bounded by ``robot_max_force_n``, so that it pushes what it runs into
    instead of passing through it. It does not touch the floor (omni-wheels
    are not simulated; the constraint carries its weight). Each arm is a link on
    a vertical revolute joint at a front corner; at rest it lies along the
    front face pointing inwards, its tip (a striking finger) on the centre line, and a
    kick swings it forward (Fig. 7c).
    """
    base_collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(BASE_HALF),
                                            physicsClientId=client)
    mast_height = config.camera_height_m - (BASE_Z + BASE_HALF[2])
    visual_parts = [dict(type=p.GEOM_BOX, half=list(BASE_HALF), color=ROBOT_COLOR)]
    if mast_height > 0.01:
        mast_x = min(max(config.camera_offset_m - 0.03, -BASE_HALF[0]), BASE_HALF[0])
        visual_parts.append(dict(type=p.GEOM_BOX, half=[0.015, 0.015, mast_height / 2],
                                 pos=[mast_x, 0, BASE_HALF[2] + mast_height / 2],
                                 color=ROBOT_COLOR))
    base_visual, colors = _visual_array(visual_parts, client=client)
    arm_half = [ARM_HALF_THICKNESS, ARM_LENGTH / 2, ARM_HALF_HEIGHT]
    # Only the finger at each arm's tip touches objects: the two fingers meet on the
    # centre line at rest and strike the object there together, through its centre, so
    # the strike spins it little (a long arm's side or a lone tip hitting a corner first
    # turned elongated objects by 30-90 deg and made the outcome erratic).
    left_collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=FINGER_RADIUS,
                                            height=2 * ARM_HALF_HEIGHT,
                                            collisionFramePosition=[0, -ARM_LENGTH, 0],
                                            physicsClientId=client)
    right_collision = p.createCollisionShape(p.GEOM_CYLINDER, radius=FINGER_RADIUS,
                                             height=2 * ARM_HALF_HEIGHT,
                                             collisionFramePosition=[0, ARM_LENGTH, 0],
                                             physicsClientId=client)
    left_visual = p.createVisualShape(p.GEOM_BOX, halfExtents=arm_half,
                                      visualFramePosition=[0, -ARM_LENGTH / 2, 0],
                                      rgbaColor=[*ROBOT_COLOR, 1], specularColor=_NO_SPECULAR,
                                      physicsClientId=client)
    right_visual = p.createVisualShape(p.GEOM_BOX, halfExtents=arm_half,
                                       visualFramePosition=[0, ARM_LENGTH / 2, 0],
                                       rgbaColor=[*ROBOT_COLOR, 1], specularColor=_NO_SPECULAR,
                                       physicsClientId=client)
    dz = ARM_Z - BASE_Z
    orientation = quat_from_yaw(yaw)
    body = p.createMultiBody(
        config.robot_mass_kg, base_collision, base_visual, [x, y, BASE_Z], orientation,
        linkMasses=[ARM_MASS, ARM_MASS], linkCollisionShapeIndices=[left_collision,
                                                                     right_collision],
        linkVisualShapeIndices=[left_visual, right_visual],
        linkPositions=[[ARM_PIVOT_X, ARM_PIVOT_Y, dz], [ARM_PIVOT_X, -ARM_PIVOT_Y, dz]],
        linkOrientations=[[0, 0, 0, 1]] * 2, linkInertialFramePositions=[[0, 0, 0]] * 2,
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2, linkParentIndices=[0, 0],
        linkJointTypes=[p.JOINT_REVOLUTE] * 2, linkJointAxis=[[0, 0, 1], [0, 0, -1]],
        physicsClientId=client)
    for i, color in enumerate(colors):
        p.changeVisualShape(body, -1, shapeIndex=i, rgbaColor=[*color, 1.0],
                            specularColor=_NO_SPECULAR, physicsClientId=client)
    for link in (-1, 0, 1):
        p.setCollisionFilterPair(body, floor, link, -1, 0, physicsClientId=client)
        p.changeDynamics(body, link, lateralFriction=0.5 if link < 0 else ARM_FRICTION,
                         restitution=0.0, physicsClientId=client)
    for j in (0, 1):
        p.setJointMotorControl2(body, j, p.POSITION_CONTROL, targetPosition=0.0,
                                force=config.kick_arm_torque_nm,
                                maxVelocity=config.kick_return_speed_rad_s,
                                physicsClientId=client)
    constraint = p.createConstraint(body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                    [x, y, BASE_Z], childFrameOrientation=orientation,
                                    physicsClientId=client)
    p.changeConstraint(constraint, maxForce=config.robot_max_force_n, physicsClientId=client)
    return RobotBody(body=body, constraint=constraint)
