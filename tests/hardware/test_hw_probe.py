"""``lexlcm driver probe``: each device looked at once, and the camera list from libdc1394."""

from __future__ import annotations

import cv2
import numpy as np
from fake_dc1394 import FakeLibdc1394
from hwhelpers import scene_image

from hardware_driver.probe import describe_cameras


def test_the_camera_list_names_guid_vendor_model_and_modes():
    fake = FakeLibdc1394(modes=(65, 69))
    assert describe_cameras(fake) == [{"guid": 0x00B09D0100A1B2C3,
                                       "vendor": "Point Grey Research",
                                       "model": "Firefly MV FFMV-03M2C",
                                       "modes": ["320x240_yuv422", "640x480_mono8"]}]


def test_probe_grabs_a_frame_and_pings_the_kicker(tmp_path, capsys):
    from lexlcm.cli import main

    rgb = scene_image((80, 60))
    cv2.imwrite(str(tmp_path / "f0.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    png = tmp_path / "probe.png"
    code = main(["driver", "probe", "--camera", f"images:{tmp_path}/f*.png", "--kicker",
                 "emulator", "--set", "driver.image_width=161", "--set",
                 "driver.image_height=121", "--out", str(png)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "IEEE 1394 cameras:" in out
    assert f"one 161x121 frame written to {png}" in out
    assert "firmware LEXKICK 2, watchdog period 250 ms, motion cap 15 s, e-stop clear" in out
    assert "kicker status: IDLE, last motion seq 0 (DONE)" in out
    written = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB)
    assert np.array_equal(written, rgb)


def test_probe_reports_a_dead_kicker_and_fails(tmp_path, capsys):
    from lexlcm.cli import main

    cv2.imwrite(str(tmp_path / "f0.png"), np.zeros((121, 161, 3), np.uint8))
    code = main(["driver", "probe", "--camera", f"images:{tmp_path}/f*.png", "--kicker",
                 str(tmp_path / "no-such-tty"), "--out", str(tmp_path / "p.png")])
    out = capsys.readouterr().out
    assert code == 1
    assert "cannot open the kicker serial port" in out
    assert "frame written to" in out                  # the camera part still ran
