"""The object file loader: the shipped set, and one clear ConfigError per kind of mistake."""

from pathlib import Path

import pybullet as p
import pytest
import yaml

from bullet_world.bodies import build_object
from bullet_world.object_set import DEFAULT_OBJECTS_PATH, ObjectSet, load_objects
from lexlcm.errors import ConfigError


def _shipped() -> dict:
    return yaml.safe_load(DEFAULT_OBJECTS_PATH.read_text())


def _write(tmp_path: Path, raw) -> Path:
    path = tmp_path / "objects.yaml"
    path.write_text(yaml.safe_dump(raw) if not isinstance(raw, str) else raw)
    return path


def test_shipped_set_has_the_papers_eight_objects():
    objects = load_objects()
    assert objects.names == ["ball", "box", "cylinder", "car",
                             "new_ball", "new_box", "new_cylinder", "new_car"]
    assert [o.label for o in objects.with_role("training")] == ["ball", "box", "cylinder", "car"]
    assert [o.label for o in objects.with_role("new")] == ["ball", "box", "cylinder", "car"]
    assert objects.labels == ["ball", "box", "cylinder", "car"]
    assert [o.shape for o in objects][:4] == ["sphere", "box", "cylinder", "car"]
    assert objects["car"].sizes["wheelbase"] == pytest.approx(0.7 * 0.24)
    # no track given: the wheels outside the body, 2 mm clear of it
    assert objects["car"].sizes["track"] == pytest.approx(0.11 + 0.02 + 0.004)


def test_track_places_the_wheels(tmp_path):
    raw = _shipped()
    raw["objects"][3]["track"] = 0.082  # under the 0.11 m body
    car = load_objects(_write(tmp_path, raw))["car"]
    client = p.connect(p.DIRECT)
    try:
        body = build_object(car, 0.0, 0.0, 0.0, client=client)
        offsets = sorted(p.getJointInfo(body.body, j, physicsClientId=client)[14][1]
                         for j in body.wheel_joints)
    finally:
        p.disconnect(client)
    assert offsets == pytest.approx([-0.041, -0.041, 0.041, 0.041])


def test_to_dict_round_trips():
    objects = load_objects()
    again = ObjectSet.from_dict(objects.to_dict(), source="again")
    assert again.objects == objects.objects


def test_bad_mass_gives_one_line_naming_file_and_key_path(tmp_path):
    raw = _shipped()
    raw["objects"][3]["mass"] = -1
    path = _write(tmp_path, raw)
    with pytest.raises(ConfigError) as info:
        load_objects(path)
    assert str(info.value) == f"{path}: objects[3].mass: expected a number in (0, inf), got -1"
    assert "\n" not in str(info.value)


def test_shipped_file_is_named_relative_to_the_package():
    error = ConfigError("x", source=load_objects().source, key_path="objects[0]")
    assert str(error) == "objects/default.yaml: objects[0]: x"


@pytest.mark.parametrize("change, key_path, fragment", [
    (lambda o: o[1].update(name="ball"), "objects[1].name", "duplicate object name 'ball'"),
    (lambda o: o[0].update(shape="cube"), "objects[0].shape", "one of 'sphere'"),
    (lambda o: o[0].pop("radius"), "objects[0].radius", "missing required key"),
    (lambda o: o[0].update(radius="big"), "objects[0].radius", "got 'big'"),
    (lambda o: o[0].update(radus=0.1), "objects[0].radus", "did you mean 'radius'"),
    (lambda o: o[2]["colors"].pop("caps"), "objects[2].colors.caps", "missing colour"),
    (lambda o: o[2]["colors"].update(cap=[1, 0, 0]), "objects[2].colors.cap", "did you mean"),
    (lambda o: o[0]["colors"].update(body=[1.5, 0, 0]), "objects[0].colors.body",
     "3 numbers in [0, 1]"),
    (lambda o: o[4]["stripes"].update(count=0), "objects[4].stripes.count", "[1, 8]"),
    (lambda o: o[3].update(wheelbase=0.5), "objects[3].wheelbase", "stick out"),
    (lambda o: o[3].update(track=0.01), "objects[3].track", "the wheels overlap"),
    (lambda o: o[0].update(role="test"), "objects[0].role", "'training'"),
], ids=["duplicate-name", "unknown-shape", "missing-size", "size-not-a-number",
        "misspelt-key", "missing-colour", "unknown-colour-part", "colour-out-of-range",
        "stripe-count", "car-geometry", "car-track", "role"])
def test_each_mistake_names_its_key_path(tmp_path, change, key_path, fragment):
    raw = _shipped()
    change(raw["objects"])
    path = _write(tmp_path, raw)
    with pytest.raises(ConfigError) as info:
        load_objects(path)
    assert info.value.key_path == key_path
    assert info.value.source == str(path)
    assert fragment in str(info.value)


def test_yaml_syntax_error_names_the_line(tmp_path):
    path = _write(tmp_path, "objects:\n  - name: a\n    label: [unclosed\n")
    with pytest.raises(ConfigError) as info:
        load_objects(path)
    assert info.value.line is not None and str(path) in str(info.value)


def test_yaml_is_loaded_safely(tmp_path):
    """A Python tag must not be constructed (safe_load), it is a YAML error."""
    path = _write(tmp_path, "objects: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_objects(path)


@pytest.mark.parametrize("raw, key_path", [
    ({"objects": []}, "objects"),
    ({"object": []}, "object"),
    ([1, 2], None),
], ids=["empty-list", "wrong-top-key", "not-a-mapping"])
def test_top_level_shape_is_checked(tmp_path, raw, key_path):
    with pytest.raises(ConfigError) as info:
        load_objects(_write(tmp_path, raw))
    assert info.value.key_path == key_path


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read object file"):
        load_objects(tmp_path / "nope.yaml")


def test_unknown_object_name_suggests():
    with pytest.raises(KeyError, match="did you mean 'new_ball'"):
        load_objects()["new_bal"]
