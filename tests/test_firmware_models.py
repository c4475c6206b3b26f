"""The pin-level AD7715 and DAC8043 models refuse what the parts would not do."""

from __future__ import annotations

from thermo_casadi.firmware.models import AD7715, DAC8043


class Bus:
    """A little bit-banging master on the AD7715's pins (SCLK idles high)."""

    def __init__(self, adc: AD7715) -> None:
        self.adc = adc
        self.sclk, self.din, self.cs, self.reset = 1, 1, 1, 1
        self.apply()

    def apply(self) -> None:
        self.adc.pins(self.sclk, self.din, self.cs, self.reset)

    def write(self, byte: int) -> None:
        self.cs = 0
        for i in range(8):
            self.sclk = 0
            self.apply()
            self.din = (byte >> (7 - i)) & 1
            self.apply()
            self.sclk = 1  # the AD7715 latches DIN on the rising edge
            self.apply()

    def read(self, bits: int) -> int:
        value = 0
        for _ in range(bits):
            self.sclk = 0  # DOUT changes on the falling edge
            self.apply()
            self.sclk = 1
            self.apply()
            value = value << 1 | self.adc.dout
        return value

    def end(self) -> None:
        self.cs = 1
        self.apply()


def _ready_adc(volts: float = 1.25) -> tuple[AD7715, Bus]:
    adc = AD7715(lambda: volts, 2.5)
    bus = Bus(adc)
    bus.write(0x10)  # communication register: next is a write to the setup register, gain 1
    bus.write(0x64)  # self-calibration, 2.4576 MHz, 50 Hz, unipolar
    bus.end()
    return adc, bus


def test_a_correct_sequence_reads_the_conversion_after_drdy() -> None:
    adc, bus = _ready_adc(1.25)
    adc.advance(0.17)
    assert adc.drdy == 1  # calibrating: 9 periods of 20 ms
    adc.advance(0.181)
    assert adc.drdy == 0
    bus.write(0x38)  # read the data register
    assert bus.read(16) == round(1.25 / 2.5 * 65535)
    bus.end()
    assert adc.violations == [] and adc.drdy == 1  # read: high until the next result


def test_a_read_before_drdy_falls_is_refused() -> None:
    adc, bus = _ready_adc()
    adc.advance(0.05)  # still calibrating
    bus.write(0x38)
    bus.read(16)
    bus.end()
    assert any("before DRDY" in v for v in adc.violations)


def test_a_setup_byte_without_the_communication_write_is_refused() -> None:
    adc = AD7715(lambda: 1.0, 2.5)
    bus = Bus(adc)
    bus.write(0x64)  # the setup byte sent first: taken as a communication byte with ZERO set
    bus.end()
    assert any("ZERO bit" in v for v in adc.violations) and adc.setup_writes == 0
    adc.advance(1.0)
    assert adc.drdy == 1  # never set up: no conversion ever


def test_cs_raised_mid_byte_and_a_write_to_the_data_register_are_refused() -> None:
    adc, bus = _ready_adc()
    bus.write(0x30)  # write to the (read-only) data register
    bus.cs = 0
    bus.sclk = 0
    bus.apply()
    bus.din = 0
    bus.apply()
    bus.sclk = 1
    bus.apply()
    bus.end()  # after one bit
    assert any("read-only" in v for v in adc.violations)
    assert any("CS raised after 1 bits" in v for v in adc.violations)


def test_dac8043_loads_twelve_bits_and_refuses_a_short_load() -> None:
    dac = DAC8043()
    clk, ld = 0, 1

    def shift(code: int, bits: int) -> None:
        nonlocal clk
        for i in range(bits):
            sri = (code >> (bits - 1 - i)) & 1
            clk = 0
            dac.pins(clk, sri, ld)
            clk = 1
            dac.pins(clk, sri, ld)

    shift(0xABC, 12)
    dac.pins(0, 0, 0)
    dac.pins(0, 0, 1)
    assert dac.code == 0xABC and dac.violations == []
    shift(0x5, 3)
    dac.pins(0, 0, 0)
    dac.pins(0, 0, 1)
    assert any("3 clocks, not 12" in v for v in dac.violations)
