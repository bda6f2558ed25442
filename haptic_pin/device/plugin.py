"""A device adapter compiled apart: a shared library exporting ``haptic_device_open`` (the C
interface of ``haptic_pin/include/haptic_device.h``; docs/guide/realtime.md writes one)."""

from __future__ import annotations

from pathlib import Path

from .._kernel_chain import _kernel
from ..exceptions import DeviceError
from .base import Device, DeviceInfo

__all__ = ["PluginDevice", "include_dir"]


def include_dir() -> Path:
    """The folder of ``haptic_device.h``, to compile a plugin against (``-I``)."""
    return Path(__file__).resolve().parent.parent / "include"


class PluginDevice(Device):
    """The device of a plugin: ``path`` the shared library, ``args`` the text its
    ``haptic_device_open`` receives (its own options: a serial number, a port). The library is
    loaded and the device opened here (its declaration is needed for the checks); the loop
    starts it.

    Raises:
        DeviceError: the library cannot be loaded, exports no ``haptic_device_open``, or its
            open failed (with the plugin's message).
    """

    def __init__(self, path, args: str = ""):
        try:
            self._device = _kernel.PluginDevice(str(Path(path).resolve()), str(args))
        except RuntimeError as exc:
            raise DeviceError(str(exc), "plugin") from None
        self.info = DeviceInfo.from_kernel(self._device.info())

    def compiled(self):
        return self._device

    def close(self) -> None:
        self._device.close()
