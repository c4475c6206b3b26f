"""``fw://``: a pyserial port with the board's C firmware behind it, compiled for the host.

URL form: ``fw://[?plant=FILE][&faults=FILE][&clock=lockstep|realtime]``, as
``sim://``; ``--device fw`` is the short form. Opening the port compiles (or
takes from the cache) ``thermo_casadi/firmware/src`` with gcc and runs it
against the pin-level AD7715 / DAC8043 models and the plant
(:class:`~thermo_casadi.firmware.hostboard.FirmwareBoard`) on a
pseudo-terminal; the driver sees an ordinary serial port.
"""

from __future__ import annotations

from ...board.clock import Clock
from ...board.simconfig import SimConfig
from ...board.urlhandler import protocol_sim
from ..hostboard import FirmwareBoard


class Serial(protocol_sim.Serial):
    """The ``fw://`` port: the host-compiled firmware instead of the Python board."""

    SCHEME = "fw"

    def start_board(self, config: SimConfig, clock: Clock) -> FirmwareBoard:
        """Start the host-compiled firmware behind the port."""
        return FirmwareBoard(config, clock).start()
