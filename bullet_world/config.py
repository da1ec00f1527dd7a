"""World parameters: the spec (:data:`WORLD_PARAMS`) and the values (:class:`WorldConfig`).

The world's YAML section is one flat mapping; every key is checked with
:func:`lexlcm.plugins.validate_params`, so a bad value is a
:class:`~lexlcm.errors.ConfigError` naming the key path
(``world.camera_pitch_deg: expected a number in [10, 89], got 5``).
Lengths are metres, angles degrees, times seconds, forces newtons.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from lexlcm.errors import ConfigError
from lexlcm.plugins import Param, validate_params

__all__ = ["WORLD_PARAMS", "WorldConfig"]

#: Every world parameter, with the default used by the tests and the shipped configs.
WORLD_PARAMS: dict[str, Param] = {
    # --- the object set (YAML, see bullet_world.object_set)
    "objects": Param(str, None, "object set file; null = the shipped eight (Fig. 8)",
                     nullable=True),
    # --- physics
    "time_step_s": Param(float, 1.0 / 240.0, "physics step", low=1e-4, high=0.02),
    "solver_iterations": Param(int, 10, "constraint solver iterations per step", low=1, high=200),
    "gravity_m_s2": Param(float, 9.81, "gravity", low=0.0, high=30.0),
    # --- scene
    "carpet_size_m": Param(float, 3.0, "side of the square carpet (3 m in the paper)",
                           low=0.5, high=20.0),
    "carpet_friction": Param(float, 0.8, "lateral friction of the floor", low=0.0, high=5.0),
    "carpet_color": Param(list, [0.16, 0.55, 0.2], "floor colour [r, g, b] in [0, 1]",
                          item=float),
    "floor_size_m": Param(float, 60.0, "side of the green floor around the carpet (visual)",
                          low=1.0, high=1000.0),
    # --- robot
    "robot_mass_kg": Param(float, 4.0, "mass of the robot's base", low=0.1, high=100.0),
    "robot_max_force_n": Param(float, 150.0, "bound of the force that drives the base",
                               low=1.0, high=10000.0),
    "robot_speed_m_s": Param(float, 0.5, "top speed of the base", low=0.01, high=5.0),
    "robot_turn_rate_deg_s": Param(float, 180.0, "top yaw rate of the base", low=1.0,
                                   high=3600.0),
    "working_distance_m": Param(float, 0.33, "robot centre to object centre when facing it",
                                low=0.2, high=2.0),
    "move_angle_deg": Param(float, 40.0, "angle of one move around the object (actions 1, 2)",
                            low=1.0, high=180.0),
    # --- kicker (two arms on vertical revolute joints, Fig. 7c)
    "kick_arm_speed_rad_s": Param(float, 27.0, "arm speed during a kick", low=0.1, high=200.0),
    "kick_arm_torque_nm": Param(float, 20.0, "arm motor torque bound", low=0.01, high=1000.0),
    "kick_angle_deg": Param(float, 40.0, "arm swing of a kick", low=5.0, high=120.0),
    "kick_gap_m": Param(float, 0.01, "before a kick the robot drives ahead until the object "
                        "is this far from the folded arms (null = kick from where it stands)",
                        low=0.0, high=0.2, nullable=True),
    "kick_release_s": Param(float, None, "an arm that struck the object retracts once it has "
                            "been apart from it this long (null = only at the end of the swing)",
                            low=0.0, high=1.0, nullable=True),
    "kick_return_speed_rad_s": Param(float, 6.0, "arm speed returning to rest", low=0.1,
                                     high=200.0),
    "kick_aim_error_m": Param(float, 0.02, "standard deviation of the sideways offset between "
                              "the kicker's centre line and the object's centre at a strike "
                              "(drawn per kick, cut at 2 standard deviations; 0 = dead centre)",
                              low=0.0, high=0.1),
    # --- camera (fixed on the robot)
    "image_width": Param(int, 320, "frame width, pixels", low=16, high=4096),
    "image_height": Param(int, 240, "frame height, pixels", low=16, high=4096),
    "camera_fov_deg": Param(float, 56.0, "vertical field of view", low=5.0, high=150.0),
    "camera_height_m": Param(float, 0.5, "camera height above the floor", low=0.05, high=5.0),
    "camera_pitch_deg": Param(float, 50.0, "camera looks this far below the horizontal",
                              low=10.0, high=89.0),
    "camera_offset_m": Param(float, 0.0, "camera position ahead of the robot centre "
                             "(negative = behind)", low=-2.0, high=2.0),
    "camera_near_m": Param(float, 0.05, "near clipping plane", low=0.001, high=1.0),
    "camera_far_m": Param(float, 8.0, "far clipping plane", low=0.5, high=1000.0),
    "light_direction": Param(list, [0.4, 0.3, 1.0], "direction towards the light, world frame",
                             item=float),
    "light_ambient": Param(float, 0.6, "ambient light coefficient", low=0.0, high=1.0),
    "light_diffuse": Param(float, 0.45, "diffuse light coefficient", low=0.0, high=1.0),
    "split_render": Param(bool, False, "draw each frame as two halves, the bottom one in a "
                          "worker process at the same time when the world may run on two CPUs "
                          "or more, else one after the other (the same pixels either way)"),
    # --- trial (section 3.3)
    "reward_scale": Param(float, 1.0, "reward per metre of object displacement",
                          low=0.0, low_open=True, high=1000.0),
    "max_kicks": Param(int, 5, "kicks per trial (5 in the paper)", low=1, high=1000),
    "max_steps": Param(int, 30, "actions per trial", low=1, high=100000),
    "spawn_radius_m": Param(float, 0.3, "object start: uniform in a disc around the carpet "
                            "centre", low=0.0, high=5.0),
    "settle_speed_m_s": Param(float, 0.01, "object counts as at rest below this speed",
                              low=1e-5, high=1.0),
    "settle_time_s": Param(float, 0.2, "it must stay below it this long", low=0.0, high=5.0),
    "settle_max_s": Param(float, 8.0, "longest wait for a kicked object to stop",
                          low=0.1, high=120.0),
    "place_settle_s": Param(float, 0.15, "physics time before the first frame of a trial "
                            "or presentation", low=0.0, high=10.0),
}


class WorldConfig:
    """Validated world parameters, read-only, one attribute per key of :data:`WORLD_PARAMS`.

    Build with :meth:`from_dict` (validates) or ``WorldConfig()`` for the defaults.
    """

    __slots__ = ("_values",)

    def __init__(self, **values: Any):
        checked = validate_params(WORLD_PARAMS, values, key_path="world", source=None)
        _check_relations(checked, source=None, key_path="world")
        object.__setattr__(self, "_values", checked)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None, *, source: str | None = None,
                  key_path: str = "world") -> "WorldConfig":
        """Validate a YAML section.

        Args:
            raw: the mapping (``None`` = all defaults).
            source: the file it came from, for messages.
            key_path: where it sits in the config, for messages.

        Raises:
            ConfigError: an unknown key, a wrong type or a value out of range.
        """
        raw = {} if raw is None else raw
        checked = validate_params(WORLD_PARAMS, raw, key_path=key_path, source=source)
        _check_relations(checked, source=source, key_path=key_path)
        config = cls.__new__(cls)
        object.__setattr__(config, "_values", checked)
        return config

    def __getattr__(self, name: str) -> Any:
        try:
            value = object.__getattribute__(self, "_values")[name]
        except KeyError:
            raise AttributeError(f"WorldConfig has no parameter {name!r}") from None
        return list(value) if isinstance(value, list) else value

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("WorldConfig is read-only; use replace()")

    def __eq__(self, other: object) -> bool:
        return isinstance(other, WorldConfig) and self._values == other._values

    def __hash__(self) -> int:
        return hash(repr(sorted(self._values.items())))

    def __repr__(self) -> str:
        return f"WorldConfig({self.to_dict()!r})"

    def replace(self, **changes: Any) -> "WorldConfig":
        """A copy with some values changed (validated)."""
        return WorldConfig.from_dict({**self._values, **changes})

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping that makes this configuration."""
        return {k: (list(v) if isinstance(v, list) else v) for k, v in self._values.items()}


def _check_relations(values: dict[str, Any], *, source: str | None, key_path: str) -> None:
    """Checks that involve more than one key, or the length of a list."""
    def fail(key: str, message: str) -> ConfigError:
        return ConfigError(message, source=source, key_path=f"{key_path}.{key}")

    color = values["carpet_color"]
    if len(color) != 3 or not all(0.0 <= c <= 1.0 for c in color):
        raise fail("carpet_color", f"expected [r, g, b] of 3 numbers in [0, 1], got {color!r}")
    light = values["light_direction"]
    if len(light) != 3 or sum(c * c for c in light) == 0.0:
        raise fail("light_direction", f"expected a non-zero [x, y, z], got {light!r}")
    if values["camera_far_m"] <= values["camera_near_m"]:
        raise fail("camera_far_m", f"must be greater than camera_near_m "
                   f"({values['camera_near_m']:g}), got {values['camera_far_m']:g}")
    if values["floor_size_m"] < values["carpet_size_m"]:
        raise fail("floor_size_m", f"must be at least carpet_size_m "
                   f"({values['carpet_size_m']:g}), got {values['floor_size_m']:g}")
    if values["spawn_radius_m"] >= values["carpet_size_m"] / 2:
        raise fail("spawn_radius_m", f"must be less than half the carpet "
                   f"({values['carpet_size_m'] / 2:g}), got {values['spawn_radius_m']:g}")
