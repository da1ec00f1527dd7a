"""The floor composed into the frames (bullet_world.camera.compose_floor) against the floor
drawn by the renderer as a body: the same frames but for the odd pixel where an object
touches the floor."""

import numpy as np
import pybullet as p
import pytest

from bullet_world import World
from bullet_world import camera as cam
from bullet_world.bodies import floor_quad

pytestmark = pytest.mark.timeout(300)


def drawn_floor(world: World) -> int:
    """The floor as a visual body of the world's client: one upward quad of the carpet's
    colour over the floor's square."""
    quad = floor_quad(world.config.floor_size_m / 2, [*world.config.carpet_color, 1.0],
                      client=world.client)
    return p.createMultiBody(0, -1, quad, [0, 0, 0], physicsClientId=world.client)


def plain_render(world: World) -> np.ndarray:
    view, config = world._camera(), world.config
    _, _, rgba, _, _ = p.getCameraImage(
        view.width, view.height, list(view.view_matrix), list(view.projection_matrix),
        lightDirection=config.light_direction, lightAmbientCoeff=config.light_ambient,
        lightDiffuseCoeff=config.light_diffuse, lightSpecularCoeff=0.0, shadow=0,
        renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
        physicsClientId=world.client)
    return np.asarray(rgba, dtype=np.uint8).reshape(view.height, view.width, 4)[:, :, :3]


def compare(world: World, name: str, trial: int, actions: list[int]):
    """Each frame of a trial composed (the world's) and drawn with a floor body."""
    pairs = []
    world.start_trial(name, trial)
    for action in [None, *actions]:
        if action is not None and world.step(action).trial_done:
            break
        composed = cam.render(world._camera(), world.config, client=world.client)
        floor = drawn_floor(world)
        pairs.append((composed, plain_render(world)))
        p.removeBody(floor, physicsClientId=world.client)
    return pairs


def test_floor_colour_is_the_colour_the_renderer_gives_the_floor():
    with World(seed=3) as world:
        world.start_trial("box", 0)
        drawn_floor(world)
        frame = plain_render(world)
    colors, counts = np.unique(frame.reshape(-1, 3), axis=0, return_counts=True)
    assert tuple(colors[np.argmax(counts)]) == tuple(cam.floor_color(world.config))
    assert counts.max() > 0.5 * frame.shape[0] * frame.shape[1]


def test_a_composed_frame_is_the_drawn_one_but_where_an_object_touches_the_floor():
    differing = total = 0
    with World(seed=5) as world:
        floor = cam.floor_color(world.config)
        for k, name in enumerate(o.name for o in world.objects):
            for composed, drawn in compare(world, name, k, [1, 0, 2, 2, 0]):
                total += 1
                diff = (composed != drawn).any(axis=2)
                if not diff.any():
                    continue
                differing += 1
                assert diff.sum() <= 2
                # the drawn floor covered an object's pixel at the object's lowest edge
                for y, x in zip(*np.nonzero(diff)):
                    assert tuple(drawn[y, x]) == tuple(floor)
                    below = drawn[min(y + 1, drawn.shape[0] - 1), x]
                    assert tuple(composed[y, x]) != tuple(floor)
                    assert tuple(below) == tuple(floor) or y + 1 == drawn.shape[0]
    assert total >= 20 and differing <= total // 5


def test_above_the_horizon_and_beyond_the_far_plane_the_frame_has_no_floor():
    with World({"camera_pitch_deg": 10.0}, seed=5) as world:
        (composed, drawn), = compare(world, "ball", 0, [])
        view = world._camera()
    mask = cam.floor_pixels(view.width, view.height, view.view_matrix,
                            view.projection_matrix, world.config.floor_size_m / 2)
    assert mask is not None and not mask[0].any() and mask[-1].all()
    rows = (composed != drawn).any(axis=2).any(axis=1)
    assert rows.sum() <= 1  # at most the row where the far plane cuts the floor
    assert np.array_equal(composed[0], drawn[0])


def test_floor_pixels_every_pixel_when_the_frame_is_all_floor():
    with World(seed=5) as world:
        world.start_trial("ball", 0)
        view = world._camera()
    assert cam.floor_pixels(view.width, view.height, view.view_matrix,
                            view.projection_matrix, world.config.floor_size_m / 2) is None
