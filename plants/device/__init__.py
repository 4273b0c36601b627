"""Live plants: a device on a serial line (pyserial) or an OPC UA server (asyncua), paced in real
time with input, rate and output limits, a watchdog and a safe input (:class:`DevicePlant`)."""

from plants.device.plant import DevicePlant

__all__ = ["DevicePlant"]
