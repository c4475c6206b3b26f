"""Which board a ``--device`` names, and the channels it will have before it is opened.

A window labels its axes before the board is opened (the board opens when
a run starts): :func:`device_channels` says what the device's channels will
be from its name alone -- a TCLab's (``tclab://``, ``tclabsim://``) with the
sample time asked for, else the DAQ board's.
"""

from __future__ import annotations

from ..channels import Channels, daq_channels
from .tclab_board import tclab_channels
from .tclab_ports import is_tclab_device


def device_channels(device: str, dt_s: float | None = None) -> Channels:
    """The channels ``device`` will have once open (the DAQ board's limit and sample time are its defaults).

    Parameters
    ----------
    device
        A ``--device`` value.
    dt_s
        A TCLab's sample time (default 1 s).

    Returns
    -------
    Channels
    """
    if is_tclab_device(device):
        return tclab_channels(1.0 if dt_s is None else dt_s)
    return daq_channels()
