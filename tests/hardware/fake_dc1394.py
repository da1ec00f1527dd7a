"""A stand-in for libdc1394's C API, for the FireFly2 backend's tests.

:class:`FakeLibdc1394` has the functions :mod:`hardware_driver.dc1394` declares,
called with the same ctypes arguments (``byref`` out-parameters, struct
pointers, enum integers) and answering with the same return codes, so the
backend runs its real code path against a camera that can be told to fail.
It models what the tests need of an IIDC camera: enumeration, a camera that
may still be streaming from a crashed run (and then takes no new mode), the
supported modes and rates, feature values with a range, and a DMA ring.
"""

from __future__ import annotations

import ctypes
import time

from hardware_driver import dc1394

DC1394_FAILURE = -1
DC1394_INVALID_VIDEO_MODE = -17   # dc1394error_t values, as in the library's types.h


class FakeLibdc1394:
    """One IIDC camera on a fake bus.

    Args:
        guid: the camera's GUID.
        streaming: the camera is transmitting at open (left so by a crashed run).
        modes: supported video mode ids; rates: supported frame-rate ids per mode.
        feature_max: the largest value every feature takes (larger ones are clamped).

    Attributes:
        calls: every function called, by name, in order.
        dequeue_failures: the next that many dequeues fail.
        corrupt_ids: ring ids of frames reported corrupt.
        open_failures: the next that many ``dc1394_camera_new`` return NULL.
    """

    def __init__(self, *, guid: int = 0x00B09D0100A1B2C3, streaming: bool = False,
                 modes: tuple[int, ...] = (65, 67, 69),
                 rates: dict[int, tuple[int, ...]] | None = None, feature_max: int = 4095):
        self.guid = guid
        self.transmitting = streaming
        self.modes = modes
        self.rates = rates or {mode: (34, 35, 36) for mode in modes}   # 7.5, 15, 30 Hz
        self.feature_max = feature_max
        self.feature_mode: dict[int, int] = {}
        self.feature_value: dict[int, int] = {f: 100 for f in dc1394.FEATURES.values()}
        self.white_balance = (500, 600)
        self.mode: int | None = None
        self.calls: list[str] = []
        self.dequeue_failures = 0
        self.corrupt_ids: set[int] = set()
        self.open_failures = 0
        self._ready: list[dc1394.VideoFrame] = []
        self._buffers: list[object] = []          # keeps pixel buffers alive
        self._next_id = 0
        self._ids = (dc1394.CameraId * 1)()
        self._ids[0].guid, self._ids[0].unit = guid, 0
        self._list = dc1394.CameraList(1, ctypes.cast(self._ids, ctypes.POINTER(dc1394.CameraId)))
        self._camera = dc1394.CameraStruct()
        self._camera.guid = guid
        self._camera.vendor, self._camera.model = b"Point Grey Research", b"Firefly MV FFMV-03M2C"
        self.capturing = False

    def __getattribute__(self, name):
        if name.startswith("dc1394_"):
            object.__getattribute__(self, "calls").append(name)
        return object.__getattribute__(self, name)

    # ------------------------------------------------------------------ test side

    def push_frame(self, pixels: bytes, *, width: int, height: int, stride: int) -> int:
        """A frame arrives in the DMA ring; returns its ring id."""
        buffer = (ctypes.c_ubyte * len(pixels)).from_buffer_copy(pixels)
        self._buffers.append(buffer)
        frame = dc1394.VideoFrame()
        frame.image = ctypes.cast(buffer, ctypes.POINTER(ctypes.c_ubyte))
        frame.size[0], frame.size[1] = width, height
        frame.stride = stride
        frame.yuv_byte_order = dc1394.DC1394_BYTE_ORDER_UYVY
        frame.timestamp = time.time_ns() // 1000
        frame.id = self._next_id
        self._next_id += 1
        self._ready.append(frame)
        return frame.id

    @property
    def waiting(self) -> int:
        return len(self._ready)

    # ------------------------------------------------------------------ the C API

    def dc1394_new(self):
        return 1

    def dc1394_free(self, context):
        pass

    def dc1394_error_get_string(self, err):
        return b"Generic failure" if err == DC1394_FAILURE else b"Invalid video mode"

    def dc1394_camera_enumerate(self, context, list_ref):
        list_ref._obj.contents = self._list
        return dc1394.DC1394_SUCCESS

    def dc1394_camera_free_list(self, camera_list):
        pass

    def dc1394_camera_new(self, context, guid):
        if self.open_failures:
            self.open_failures -= 1
            return ctypes.POINTER(dc1394.CameraStruct)()
        return ctypes.pointer(self._camera) if guid == self.guid \
            else ctypes.POINTER(dc1394.CameraStruct)()

    def dc1394_camera_free(self, camera):
        pass

    def dc1394_reset_bus(self, camera):
        return dc1394.DC1394_SUCCESS

    def dc1394_video_set_transmission(self, camera, switch):
        self.transmitting = switch == dc1394.DC1394_ON
        return dc1394.DC1394_SUCCESS

    def dc1394_video_set_operation_mode(self, camera, mode):
        return dc1394.DC1394_SUCCESS

    def dc1394_video_set_iso_speed(self, camera, speed):
        return dc1394.DC1394_SUCCESS

    def dc1394_video_get_supported_modes(self, camera, modes_ref):
        modes = modes_ref._obj
        modes.num = len(self.modes)
        for i, mode in enumerate(self.modes):
            modes.modes[i] = mode
        return dc1394.DC1394_SUCCESS

    def dc1394_video_get_supported_framerates(self, camera, mode, rates_ref):
        rates = rates_ref._obj
        supported = self.rates.get(mode, ())
        rates.num = len(supported)
        for i, rate in enumerate(supported):
            rates.framerates[i] = rate
        return dc1394.DC1394_SUCCESS

    def dc1394_video_set_mode(self, camera, mode):
        if self.transmitting:   # an IIDC camera takes no new format while it streams
            return DC1394_FAILURE
        if mode not in self.modes:
            return DC1394_INVALID_VIDEO_MODE
        self.mode = mode
        return dc1394.DC1394_SUCCESS

    def dc1394_video_set_framerate(self, camera, rate):
        return dc1394.DC1394_SUCCESS

    def dc1394_feature_set_mode(self, camera, feature, mode):
        self.feature_mode[feature] = mode
        return dc1394.DC1394_SUCCESS

    def dc1394_feature_set_value(self, camera, feature, value):
        self.feature_value[feature] = min(int(value), self.feature_max)
        return dc1394.DC1394_SUCCESS

    def dc1394_feature_get_value(self, camera, feature, value_ref):
        value_ref._obj.value = self.feature_value[feature]
        return dc1394.DC1394_SUCCESS

    def dc1394_feature_whitebalance_set_value(self, camera, u_b, v_r):
        self.white_balance = (min(int(u_b), self.feature_max), min(int(v_r), self.feature_max))
        return dc1394.DC1394_SUCCESS

    def dc1394_feature_whitebalance_get_value(self, camera, u_b_ref, v_r_ref):
        u_b_ref._obj.value, v_r_ref._obj.value = self.white_balance
        return dc1394.DC1394_SUCCESS

    def dc1394_capture_setup(self, camera, buffers, flags):
        self.capturing = True
        return dc1394.DC1394_SUCCESS

    def dc1394_capture_stop(self, camera):
        self.capturing = False
        self._ready.clear()
        return dc1394.DC1394_SUCCESS

    def dc1394_capture_get_fileno(self, camera):
        return -1

    def dc1394_capture_dequeue(self, camera, policy, frame_ref):
        if self.dequeue_failures:
            self.dequeue_failures -= 1
            return DC1394_FAILURE
        if self._ready:
            frame_ref._obj.contents = self._ready.pop(0)
        return dc1394.DC1394_SUCCESS

    def dc1394_capture_is_frame_corrupt(self, camera, frame_ptr):
        return dc1394.DC1394_TRUE if frame_ptr.contents.id in self.corrupt_ids else 0

    def dc1394_capture_enqueue(self, camera, frame_ptr):
        return dc1394.DC1394_SUCCESS
