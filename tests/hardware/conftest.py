"""Fixtures of the hardware-driver tests: a firmware emulator on a pty and a driver rig on memq.

Scenes and the scene camera live in hwhelpers.py.
"""

from __future__ import annotations

import lcm
import pytest
from hwhelpers import SCENE_CONFIG, SceneCamera

from hardware_driver.config import DriverConfig
from hardware_driver.emulator import KickerEmulator
from hardware_driver.kicker import KickerLink
from hardware_driver.node import Driver
from lexlcm.bus.node import Node
from lexlcm.core.features import GreenCarpetPerception


@pytest.fixture
def emulator():
    """A running :class:`KickerEmulator` (fast motions); stopped at teardown."""
    emu = KickerEmulator(motion_s=0.02)
    emu.start()
    yield emu
    emu.stop()


class Rig:
    """A driver and a learner-side node on one memq instance, plus the emulator behind the kicker."""

    def __init__(self, emulator: KickerEmulator, scene, *, on_frame=None, **config):
        self.emulator = emulator
        self.lc = lcm.LCM("memq://")
        self.config = DriverConfig(**{**SCENE_CONFIG, **config})
        self.driver_node = Node("hardware_driver", lc=self.lc, heartbeat_period_s=None)
        self.learner = Node("learner", lc=self.lc, heartbeat_period_s=None)
        self.camera = SceneCamera(scene, emulator.firmware, on_frame=on_frame)
        self.kicker = KickerLink(emulator.port, ack_timeout_s=self.config.kicker_ack_timeout_s,
                                 motion_timeout_s=self.config.kicker_motion_timeout_s)
        self.driver = Driver(self.driver_node, self.camera, self.kicker, self.config,
                             GreenCarpetPerception())
        self.frames: dict[int, object] = {}
        self.events: list = []
        self.results: list = []
        from lexlcm.bus.node import CAMERA, STEP_RESULT, TRIAL_EVENT
        from lexlcm.msgs import camera_frame_t, step_result_t, trial_event_t

        self.learner.subscribe(CAMERA, camera_frame_t,
                               lambda ch, m: self.frames.setdefault(m.frame_seq, m))
        self.learner.subscribe(TRIAL_EVENT, trial_event_t, lambda ch, m: self.events.append(m))
        self.learner.subscribe(STEP_RESULT, step_result_t, lambda ch, m: self.results.append(m))
        self.driver.open()

    def close(self) -> None:
        self.driver.close()
        self.driver_node.close()
        self.learner.close()


@pytest.fixture
def rig_factory(emulator):
    """``rig_factory(scene, **driver_params) -> Rig``; closed at teardown."""
    rigs: list[Rig] = []

    def make(scene, **config) -> Rig:
        rig = Rig(emulator, scene, **config)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()
