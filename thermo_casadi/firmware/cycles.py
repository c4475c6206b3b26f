"""Machine cycles of the firmware's paths, counted by s51 (``scripts/firmware_cycles.py`` prints them)."""

from __future__ import annotations

from ..board.protocol import Cmd, encode_frame
from .s51 import S51Engine

#: Bits on the wire per UART byte (start, 8 data, stop).
UART_BITS = 10


def measure_cycles(engine: S51Engine) -> dict[str, float]:
    """Count the cycles of an EXCHANGE, a bad-CRC frame, the timer tick and an AD7715 read.

    ``exchange_cycles`` runs from the receive interrupt of the request's first
    byte to the end of the reply's last byte on the wire (the last SBUF write
    plus one byte time); it includes waiting for the UART at the line rate.
    ``worst_path_cycles`` is the bad-CRC frame, one timer tick and one AD7715
    read on top of an EXCHANGE: all of it within one sample.

    Parameters
    ----------
    engine
        A running :class:`S51Engine` with the models attached.

    Returns
    -------
    dict
        Cycle counts, their share of the 55 ms sample, and the clock they refer to.
    """
    spec = engine.spec
    per_cycle = 12  # oscillator clocks per machine cycle
    byte_cycles = UART_BITS * spec.machine_hz / spec.baud
    engine.run_for(0.25)  # boot and the AD7715's calibration: reads happen from here on

    def frame_cycles(request: bytes) -> tuple[float, int]:
        engine.mark()
        reply = engine.exchange(request)
        t_rx, t_tx = engine.value("t_rx"), engine.value("t_tx")
        return (t_tx - t_rx) / per_cycle + byte_cycles, len(reply)

    exchange, exchange_bytes = frame_cycles(encode_frame(7, Cmd.EXCHANGE, (1500).to_bytes(2, "big")))
    broken = bytearray(encode_frame(8, Cmd.EXCHANGE, (1500).to_bytes(2, "big")))
    broken[4] ^= 0x01
    bad_crc, _ = frame_cycles(bytes(broken))
    engine.run_for(0.05)
    adc_read = (engine.value("t_adc1") - engine.value("t_adc0")) / per_cycle
    state = engine.state()
    isr_clocks = _number(state, "Time in isr")
    ticks = engine.value("n_isr")
    # both interrupts count in "Time in isr"; the UART one is short and rare next to 1000 ticks/s
    tick_isr = isr_clocks / per_cycle / max(ticks, 1)
    sample = 0.055 * spec.machine_hz
    worst = exchange + bad_crc + tick_isr + adc_read
    return {
        "crystal_hz": spec.crystal_hz,
        "baud": spec.baud,
        "sample_cycles": sample,
        "exchange_cycles": exchange,
        "exchange_reply_bytes": exchange_bytes,
        "exchange_share_of_sample": exchange / sample,
        "bad_crc_cycles": bad_crc,
        "tick_isr_cycles": tick_isr,
        "adc_read_cycles": adc_read,
        "worst_path_cycles": worst,
        "worst_share_of_sample": worst / sample,
        "uart_byte_cycles": byte_cycles,
    }


def _number(text: str, label: str) -> float:
    for line in text.splitlines():
        if line.strip().startswith(label):
            clks = line.split("(")[-1].split()[0]
            return float(clks)
    return 0.0
