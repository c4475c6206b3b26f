"""Build the firmware for a board file and count its machine cycles in s51 (docs/firmware.md).

    python scripts/firmware_cycles.py [configs/boards/at89c2051.yaml]

Prints the sizes sdcc reports and the cycles of an EXCHANGE (first request
byte received to last reply byte on the wire), a bad-CRC frame, the 1 ms
timer tick and an AD7715 read, against the 55 ms sample at the board's crystal.
Cycle counts are simulated, so they do not depend on the machine's load.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

from thermo_casadi.firmware import build_firmware, load_board_spec
from thermo_casadi.firmware.cycles import measure_cycles
from thermo_casadi.firmware.s51 import S51Engine


def main(argv: list[str]) -> int:
    """Build, run in s51, print the table; returns the exit status."""
    spec = load_board_spec(Path(argv[0]) if argv else None)
    with tempfile.TemporaryDirectory() as tmp:
        result = build_firmware(spec, tmp)
        print(
            f"{spec.name}: code {result.code_bytes}/{result.code_budget} bytes, internal RAM "
            f"{result.iram_bytes}/{result.iram_budget} bytes ({result.iram_static_bytes} below the stack, "
            f"{result.stack_bytes} left for it); {result.toolchain.split(' (')[0]}"
        )
        with S51Engine(result.ihx, spec) as engine:
            cycles = measure_cycles(engine)
            state = engine.state()
    sample = cycles["sample_cycles"]
    print(f"crystal {spec.crystal_hz} Hz, {spec.baud} baud: one 55 ms sample = {sample:.0f} machine cycles")
    for key, label in (
        ("exchange_cycles", "EXCHANGE, first byte in to last byte out"),
        ("bad_crc_cycles", "bad-CRC frame to its ERROR reply"),
        ("tick_isr_cycles", "timer tick (watchdog, ms clock)"),
        ("adc_read_cycles", "AD7715 read (communication write + 16 bits)"),
        ("worst_path_cycles", "worst path: all four in one sample"),
    ):
        print(f"  {label:46s} {cycles[key]:8.0f} cycles  {100 * cycles[key] / sample:5.1f} % of the sample")
    sp = [line for line in state.splitlines() if "stack pointer" in line]
    if sp:
        print("  s51: " + sp[0].strip())
    print(json.dumps({k: round(v, 1) if isinstance(v, float) else v for k, v in cycles.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
