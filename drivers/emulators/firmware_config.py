"""`[emulator.firmware]`: the board behind `device = "firmware"` (serial only), i.e.
the compiled tools/rigdaq sketch on an emulated ATmega328P (simavr) and the analog front end
between it and the simulated rig. Defaults: an Arduino Uno on 5 V, the wiring of
docs/firmware.md, and the serial driver's default calibration (1023 counts = 30 cm, 4095
counts = 12 V) holds for them."""

from __future__ import annotations

from pydantic import Field

from rigd.control.params import Params
from rigd.drivers.sim.config import SimDriverConfig


class FirmwareConfig(Params):
    elf: str | None = Field(None, description="the firmware ELF (default: build/firmware/"
                            "rigdaq.elf, built by tools/build_firmware.sh)")
    mcu: str = Field("atmega328p", description="simavr's MCU name")
    f_cpu_hz: int = Field(16_000_000, gt=0, description="the MCU clock (the Uno's crystal)")
    vcc_v: float = Field(5.0, gt=0.0, le=50.0, description="supply: a PWM pin's high level")
    avcc_v: float = Field(5.0, gt=0.0, le=50.0, description="the ADC reference of "
                          "analogRead() "
                          "(DEFAULT = AVCC; simavr's own default is 3.3 V, not the Uno's 5 V)")
    aref_v: float = Field(5.0, gt=0.0, le=50.0, description="the AREF pin (unused by the sketch)")
    adc_channels: list[int] = Field([0, 1], description="ADC input of each tank's sensor "
                                    "(A0, A1)")
    sensor_v_per_cm: float = Field(5.0 / 30.0, gt=0.0, le=100.0, description="level sensor "
                                   "output [V per cm]: 30 cm gives AVCC")
    sensor_offset_v: float = Field(0.0, ge=-50.0, le=50.0, description="sensor output at 0 cm "
                                   "[V]")
    filter_rc_s: float = Field(0.0047, gt=0.0, le=60.0, description="RC low-pass between a "
                               "PWM pin and its amplifier (4.7 kOhm, 1 uF)")
    amp_gain: float = Field(2.4, gt=0.0, le=1000.0, description="pump amplifier gain [V/V]: "
                            "5 V in, 12 V out")
    amp_max_v: float = Field(12.0, gt=0.0, le=1000.0, description="the amplifier's output "
                             "rail [V]")
    step_s: float = Field(0.001, gt=0.0, le=0.01, description="MCU time between two updates "
                          "of the ADC inputs and the pump voltages")

    def adc_step_cm(self) -> float:
        """One ADC count in cm of level (simavr scales by 1023; a real ATmega by 1024)."""
        return self.avcc_v / 1023 / self.sensor_v_per_cm

    def sim_equivalent(self, plant: SimDriverConfig) -> SimDriverConfig:
        """The emulator's plant as the sim driver, with the front end's ADC step as its sensor
        quantisation: what a firmware-in-the-loop run should match (tests/drivers/test_hil_drivers.py).
        The quantisation is what tells the two apart (on config/hil-firmware.toml it moves
        sqrt(int u^2 dt) by 2.6 and 5.1 %); the RC filter's 4.7 ms lag moves it by 0.1 %,
        left out."""
        step = self.adc_step_cm()
        return plant.model_copy(update={"tanks": [t.model_copy(update={"quant": step})
                                                  for t in plant.tanks]})
