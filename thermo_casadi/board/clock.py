"""The two clocks of an emulated board, named once for the driver, the simulator and the CLI.

``lockstep`` advances the plant exactly one sample per "set DAC then read
ADC" exchange (virtual board time: reproducible, as fast as the line allows);
``realtime`` advances it with the wall clock. Every command's ``--clock``
defaults to :data:`DEFAULT_CLOCK`.
"""

from __future__ import annotations

from typing import Literal

Clock = Literal["lockstep", "realtime"]
CLOCKS: tuple[str, ...] = ("lockstep", "realtime")
DEFAULT_CLOCK: Clock = "lockstep"
