"""World parameters: WORLD_PARAMS validation through lexlcm.plugins.validate_params."""

import pytest

from bullet_world import World, WorldConfig, WORLD_PARAMS
from lexlcm.errors import ConfigError


def test_defaults_are_the_spec_defaults():
    config = WorldConfig()
    assert config.to_dict() == {k: p.default for k, p in WORLD_PARAMS.items()}
    assert config.max_kicks == 5 and config.carpet_size_m == 3.0
    assert (config.image_width, config.image_height) == (320, 240)


@pytest.mark.parametrize("raw, key_path, fragment", [
    ({"camera_pitch": 50}, "world.camera_pitch", "did you mean 'camera_pitch_deg'"),
    ({"camera_pitch_deg": 5}, "world.camera_pitch_deg", "in [10, 89]"),
    ({"max_kicks": 2.5}, "world.max_kicks", "an integer"),
    ({"reward_scale": 0}, "world.reward_scale", "(0, 1000]"),
    ({"carpet_color": [0.1, 0.5]}, "world.carpet_color", "3 numbers"),
    ({"camera_near_m": 0.5, "camera_far_m": 0.6, "camera_fov_deg": 50}, None, None),
    ({"camera_near_m": 0.9, "camera_far_m": 0.6}, "world.camera_far_m", "greater than"),
    ({"spawn_radius_m": 1.6}, "world.spawn_radius_m", "half the carpet"),
], ids=["misspelt", "pitch-range", "int-type", "scale-open-low", "colour-length",
        "valid-camera", "far-before-near", "spawn-off-carpet"])
def test_bad_values_name_the_key_path(raw, key_path, fragment):
    if key_path is None:
        assert WorldConfig.from_dict(raw).camera_far_m == 0.6
        return
    with pytest.raises(ConfigError) as info:
        WorldConfig.from_dict(raw, source="run.yaml")
    assert info.value.key_path == key_path
    assert str(info.value).startswith(f"run.yaml: {key_path}: ")
    assert fragment in str(info.value)


def test_world_validates_a_mapping():
    with pytest.raises(ConfigError, match="world.max_kicks"):
        World({"max_kicks": 0})


def test_config_is_read_only_and_replace_validates():
    config = WorldConfig()
    with pytest.raises(AttributeError):
        config.max_kicks = 3
    assert config.replace(max_kicks=3).max_kicks == 3
    with pytest.raises(ConfigError):
        config.replace(max_kicks=-3)
    assert WorldConfig.from_dict(config.to_dict()) == config
