"""Test images (section 3.5): seeded views, .npz round trip, no disturbance of a training world."""

import numpy as np
import pytest

from bullet_world import World
from bullet_world.testimages import (FIELDS, generate_test_images, load_test_images, main,
                                     save_test_images)
from lexlcm.errors import ConfigError


@pytest.fixture(scope="module")
def small_set():
    return generate_test_images(n_per_object=2, seed=3)


def test_views_of_every_object_with_labels(small_set):
    images = small_set
    assert images["images"].shape == (16, 240, 320, 3) and images["images"].dtype == np.uint8
    assert images["names"].tolist()[:4] == ["ball", "ball", "box", "box"]
    assert images["labels"].tolist()[-2:] == ["car", "car"]
    assert set(images["roles"].tolist()) == {"training", "new"}
    assert np.isnan(images["axis_image_deg"][0]) and not np.isnan(images["axis_image_deg"][2])
    # varied viewpoints: no two views of one object alike
    assert images["distance_m"][0] != images["distance_m"][1]
    assert not np.array_equal(images["images"][0], images["images"][1])


def test_same_seed_same_images_other_seed_other_images(small_set):
    again = generate_test_images(n_per_object=2, seed=3, names=["ball", "box"])
    assert np.array_equal(again["images"], small_set["images"][:4])
    other = generate_test_images(n_per_object=2, seed=4, names=["ball", "box"])
    assert not np.array_equal(other["images"], small_set["images"][:4])


def test_npz_round_trip_without_pickle(small_set, tmp_path):
    path = save_test_images(tmp_path / "views.npz", small_set)
    loaded = load_test_images(path)
    assert sorted(loaded) == sorted(FIELDS)
    for key in FIELDS:
        assert loaded[key].dtype != object
        np.testing.assert_array_equal(loaded[key], small_set[key])


def test_load_refuses_what_is_not_a_test_image_set(tmp_path):
    np.savez_compressed(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ConfigError, match="not a test-image set"):
        load_test_images(tmp_path / "other.npz")
    with pytest.raises(ConfigError, match="cannot read"):
        load_test_images(tmp_path / "missing.npz")


def test_command_line(tmp_path, capsys):
    out = tmp_path / "cli.npz"
    assert main(["--out", str(out), "--n", "1", "--seed", "0", "--names", "box,car"]) == 0
    assert load_test_images(out)["names"].tolist() == ["box", "car"]
    assert main(["--out", str(out), "--n", "1", "--names", "boxx"]) == 2
    assert "no object 'boxx'" in capsys.readouterr().err


def _run_trial(world, generate_in_between: bool):
    world.start_trial("box", 0, relative_yaw_deg=30)
    results = [world.step(0), world.step(1)]
    before = world.ground_truth()
    if generate_in_between:
        generate_test_images(n_per_object=1, seed=9, names=["car", "cylinder"])
        assert world.ground_truth().object_position == before.object_position
        assert world.ground_truth().robot_pose == before.robot_pose
    results += [world.step(2), world.step(0)]
    return results


def test_generation_does_not_disturb_a_training_world():
    """Rendering test images uses its own client and generator: a training world
    run with generation in the middle gives the very same steps as one without."""
    with World(seed=21) as plain, World(seed=21) as disturbed:
        expected = _run_trial(plain, False)
        got = _run_trial(disturbed, True)
        # and the next trial's random start is untouched too
        assert np.array_equal(plain.start_trial("car", 1).rgb,
                              disturbed.start_trial("car", 1).rgb)
    for a, b in zip(expected, got):
        assert (a.reward, a.displacement_m, a.object_lost, a.kicks, a.trial_done) == \
               (b.reward, b.displacement_m, b.object_lost, b.kicks, b.trial_done)
        assert np.array_equal(a.rgb, b.rgb)
