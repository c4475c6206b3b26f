"""The TCLab's physics: two heaters, two TMP36 sensors, one energy balance (``kind: tclab`` plant files).

Each heater (a TIP31C transistor, node ``H``) is a lumped mass heated by
its PWM power and cooled by natural convection and radiation to the
ambient; the two share heat through the air gap and the board
(convection and radiation over the area ``As``). Each TMP36 (node ``S``)
lags its heater by a first-order time constant (the sensor is pressed to
the transistor through a thermal pad, not built in)::

    m cp dH1/dt = U A (Ta - H1) + eps sigma A (Ta^4 - H1^4) + Q12 + P1
    m cp dH2/dt = U A (Ta - H2) + eps sigma A (Ta^4 - H2^4) - Q12 + P2
    Q12 = U As (H2 - H1) + eps sigma As (H2^4 - H1^4)
    dS_i/dt = (H_i - S_i) / tau_sensor
    P_i = alpha_i * 100 * pwm_i / pwm_ref_i      (W; alpha_i in W per % at the default PWM limit)

integrated by RK4 in sub-steps of at most :data:`MAX_STEP_S`. The numbers
and their sources are in docs/tclab.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import ConfigReader

#: Stefan-Boltzmann constant, W/(m^2 K^4).
SIGMA = 5.67e-8
#: Largest RK4 sub-step, s (the fastest time constant, the sensor's, is ~30 s).
MAX_STEP_S = 0.5
KELVIN = 273.15
#: The plant-file kind of a TCLab.
KIND = "tclab"
#: The firmware versions the emulator speaks (TCLab-sketch releases).
FIRMWARES = ("1.4", "2.0.1")


@dataclass(frozen=True)
class TCLabFaults:
    """What goes wrong on an emulated TCLab, and when (board time in s; ``inf`` = never).

    Parameters
    ----------
    stuck_sensor_at_s
        T1's reading freezes at its value then (a TMP36 come loose from the heater, a dead ADC input).
    heater_detached_at_s
        Heater 1 gets no power from then on; the firmware still reports its command.
    silent_at_s
        The board stops answering (a hung sketch, a pulled cable); the PWM keeps its last duty,
        as the firmware has no watchdog.
    garbage_prob
        Probability that a reply is preceded by a line of random bytes (line noise, a half-read boot message).
    """

    stuck_sensor_at_s: float = math.inf
    heater_detached_at_s: float = math.inf
    silent_at_s: float = math.inf
    garbage_prob: float = 0.0


FAULT_KEYS = tuple(f.name for f in dataclasses.fields(TCLabFaults))


def faults_from_reader(reader: ConfigReader) -> TCLabFaults:
    """Read a TCLab ``faults:`` mapping (strict).

    Parameters
    ----------
    reader
        The ``faults`` section.

    Returns
    -------
    TCLabFaults
    """
    reader.check_keys(FAULT_KEYS)
    times = {
        k: reader.number(k, minimum=0.0) if reader.has(k) else math.inf
        for k in FAULT_KEYS
        if k.endswith("_at_s")
    }
    return TCLabFaults(**times, garbage_prob=reader.number("garbage_prob", 0.0, minimum=0.0, maximum=1.0))


@dataclass(frozen=True)
class TCLabParams:
    """The numbers of one TCLab (defaults: the course model, four numbers fitted to measured records; docs/tclab.md).

    Parameters
    ----------
    name
        Label.
    ambient_c
        Room temperature, C (both heaters and sensors start there).
    u_w_per_m2k
        Convective heat-transfer coefficient, W/(m^2 K).
    area_m2
        Each heater's surface to the room, m^2.
    coupling_area_m2
        The surface through which the two heaters exchange heat, m^2.
    mass_kg, cp_j_per_kgk
        Each heater's mass and heat capacity.
    emissivity
        Of the heaters' surfaces.
    alpha1_w_per_pct, alpha2_w_per_pct
        Heater power per % of command at the default PWM limits (``pwm_ref1``, ``pwm_ref2``).
    pwm_ref1, pwm_ref2
        The PWM limits (of 255) at which ``alpha`` was measured: the firmware's defaults 200 and 100.
    tau_sensor_s
        Heater-to-sensor lag, s.
    noise_std_c
        Gaussian noise of each TMP36 reading before the ADC, C.
    seed
        Seeds the noise.
    dt_s
        Plant time per sample of the lock-step clock (the host's ``Q1`` command), s.
    firmware
        The emulated firmware's version: ``"1.4"`` (one ADC read per temperature) or ``"2.0.1"``
        (the mean of ten, binary commands).
    boot_s
        How long the Uno ignores the line after the port is opened (the DTR reset and boot loader), s.
    faults
        Its faults (none by default).
    """

    name: str = "tclab"
    ambient_c: float = 23.0
    u_w_per_m2k: float = 10.0
    area_m2: float = 1.2e-3
    coupling_area_m2: float = 1.08e-3
    mass_kg: float = 0.0078
    cp_j_per_kgk: float = 500.0
    emissivity: float = 0.9
    alpha1_w_per_pct: float = 0.0193
    alpha2_w_per_pct: float = 0.0145
    pwm_ref1: float = 200.0
    pwm_ref2: float = 100.0
    tau_sensor_s: float = 30.0
    noise_std_c: float = 0.04
    seed: int = 0
    dt_s: float = 1.0
    firmware: str = "2.0.1"
    boot_s: float = 1.0
    faults: TCLabFaults = TCLabFaults()

    def replace(self, **changes: Any) -> TCLabParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a plant file's keys (with ``kind: tclab``; faults that never happen left out)."""
        d = dataclasses.asdict(self)
        d["faults"] = {k: v for k, v in d["faults"].items() if v not in (math.inf, 0.0)}
        return {"kind": KIND, **d}


#: Plant-file keys of ``kind: tclab`` (besides ``kind``, ``description``, ``faults``).
TCLAB_KEYS = tuple(f.name for f in dataclasses.fields(TCLabParams) if f.name != "faults")


def params_from_reader(reader: ConfigReader, name: str = "tclab") -> TCLabParams:
    """Read a ``kind: tclab`` plant mapping (strict: unknown keys are errors).

    Parameters
    ----------
    reader
        The plant file's top level.
    name
        Default label (the file name).

    Returns
    -------
    TCLabParams

    Raises
    ------
    ConfigError
        Another kind, an unknown key or a value out of range (file, key and value named).
    """
    if reader.raw("kind") != KIND:  # the kind first: a DAQ chip's file is not a TCLab's with bad keys
        raise reader.error("kind", reader.raw("kind"), f"{KIND} (a TCLab plant file; docs/tclab.md)")
    reader.check_keys(("kind", "description", "faults", *TCLAB_KEYS), required=("kind",))
    faults = faults_from_reader(reader.section("faults")) if reader.has("faults") else TCLabFaults()
    d = TCLabParams()
    positive = {"exclusive_minimum": True, "minimum": 0.0}
    return TCLabParams(
        name=reader.string("name", name),
        ambient_c=reader.number("ambient_c", d.ambient_c, minimum=-20.0, maximum=50.0),
        u_w_per_m2k=reader.number("u_w_per_m2k", d.u_w_per_m2k, **positive),
        area_m2=reader.number("area_m2", d.area_m2, **positive),
        coupling_area_m2=reader.number("coupling_area_m2", d.coupling_area_m2, minimum=0.0),
        mass_kg=reader.number("mass_kg", d.mass_kg, **positive),
        cp_j_per_kgk=reader.number("cp_j_per_kgk", d.cp_j_per_kgk, **positive),
        emissivity=reader.number("emissivity", d.emissivity, minimum=0.0, maximum=1.0),
        alpha1_w_per_pct=reader.number("alpha1_w_per_pct", d.alpha1_w_per_pct, minimum=0.0, maximum=0.1),
        alpha2_w_per_pct=reader.number("alpha2_w_per_pct", d.alpha2_w_per_pct, minimum=0.0, maximum=0.1),
        pwm_ref1=reader.number("pwm_ref1", d.pwm_ref1, minimum=1.0, maximum=255.0),
        pwm_ref2=reader.number("pwm_ref2", d.pwm_ref2, minimum=1.0, maximum=255.0),
        tau_sensor_s=reader.number("tau_sensor_s", d.tau_sensor_s, **positive),
        noise_std_c=reader.number("noise_std_c", d.noise_std_c, minimum=0.0, maximum=5.0),
        seed=reader.integer("seed", d.seed, minimum=0),
        dt_s=reader.number("dt_s", d.dt_s, minimum=0.01, maximum=60.0),
        firmware=reader.choice("firmware", FIRMWARES, d.firmware),
        boot_s=reader.number("boot_s", d.boot_s, minimum=0.0, maximum=10.0),
        faults=faults,
    )


def load_tclab_params(path: str | Path | None) -> TCLabParams:
    """Read a ``kind: tclab`` plant file (``None``: the defaults, as ``configs/plants/tclab.yaml``)."""
    if path is None:
        return TCLabParams()
    path = Path(path)
    return params_from_reader(ConfigReader.from_file(path, "plants"), name=path.stem)


class TCLabPlant:
    """The two-heater energy balance; state ``[H1, H2, S1, S2]`` in C.

    Parameters
    ----------
    params
        The TCLab's numbers.
    """

    def __init__(self, params: TCLabParams | None = None) -> None:
        self.params = params or TCLabParams()
        self.reset()

    def reset(self) -> None:
        """Every node at the ambient temperature."""
        ta = self.params.ambient_c
        self.state = [ta, ta, ta, ta]

    @property
    def heater_c(self) -> tuple[float, float]:
        """The two heaters' temperatures, C."""
        return self.state[0], self.state[1]

    @property
    def sensor_c(self) -> tuple[float, float]:
        """What the two TMP36 sense (before noise and the ADC), C."""
        return self.state[2], self.state[3]

    def power_w(self, pwm1: float, pwm2: float) -> tuple[float, float]:
        """Heater powers for the two 8-bit PWM duties (0..255), W."""
        p = self.params
        return p.alpha1_w_per_pct * 100.0 * pwm1 / p.pwm_ref1, p.alpha2_w_per_pct * 100.0 * pwm2 / p.pwm_ref2

    def derivative(self, x: list[float], q1_w: float, q2_w: float) -> list[float]:
        """``d[H1, H2, S1, S2]/dt`` for heater powers ``q1_w``, ``q2_w``."""
        p = self.params
        ta = p.ambient_c + KELVIN
        h1, h2 = x[0] + KELVIN, x[1] + KELVIN
        rad = p.emissivity * SIGMA
        q12 = p.u_w_per_m2k * p.coupling_area_m2 * (h2 - h1) + rad * p.coupling_area_m2 * (h2**4 - h1**4)
        mc = p.mass_kg * p.cp_j_per_kgk

        def loss(h: float) -> float:
            return p.u_w_per_m2k * p.area_m2 * (ta - h) + rad * p.area_m2 * (ta**4 - h**4)

        return [
            (loss(h1) + q12 + q1_w) / mc,
            (loss(h2) - q12 + q2_w) / mc,
            (x[0] - x[2]) / p.tau_sensor_s,
            (x[1] - x[3]) / p.tau_sensor_s,
        ]

    def step(self, pwm1: float, pwm2: float, dt_s: float) -> None:
        """Advance ``dt_s`` with the two PWM duties held (RK4, sub-steps of at most :data:`MAX_STEP_S`)."""
        q1, q2 = self.power_w(pwm1, pwm2)
        n = max(1, int(-(-dt_s // MAX_STEP_S)))
        h = dt_s / n
        x = self.state
        for _ in range(n):
            k1 = self.derivative(x, q1, q2)
            k2 = self.derivative([a + 0.5 * h * b for a, b in zip(x, k1, strict=True)], q1, q2)
            k3 = self.derivative([a + 0.5 * h * b for a, b in zip(x, k2, strict=True)], q1, q2)
            k4 = self.derivative([a + h * b for a, b in zip(x, k3, strict=True)], q1, q2)
            ks = zip(x, k1, k2, k3, k4, strict=True)
            x = [a + h / 6.0 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in ks]
        self.state = x
