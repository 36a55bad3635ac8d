"""Firmware in the loop: the serial DAQ's real firmware (tools/rigdaq, compiled) on an emulated
ATmega328P (simavr, avr.py), its UART0 on a pty published where the driver expects its port,
coupled to the simulated rig through a modelled analog front end:

  level [cm] -> sensor (V/cm) -> ADC0/ADC1 (against AVCC)      the MCU's analogRead()
  OCR1A/OCR1B duty -> RC low-pass -> amplifier (gain, rail)     the pumps [V]

The plant's time is the MCU's cycle count (EmulatedRig's clock), and the harness paces the MCU
to the wall clock, so millis(), the baud rate and the daemon's deadlines agree. The emulator
never decodes the protocol: what the pumps get is what the firmware put in its registers, and
the firmware's own watchdog (seen on the L LED, PB5) is the one that zeroes them.
"""

from __future__ import annotations

import math
import os
import random
import threading
from pathlib import Path

from rigd import files
from rigd.drivers.serial.config import SerialDriverConfig

from . import avr as avr_mod
from .pty_link import PublishedPty
from .config import EmulatorConfig
from .rig import EmulatedRig, Log, stdout_log

ELF_BYTES = 16 << 20  # the MCU's flash is 32 kB; an ELF with its debug sections a few MB
LINE_FAULTS = {"silent": "mute", "garbage": "noise", "bad_checksum": "flip"}  # the wire's
LINE_SAYS = {"mute": "drops the device's bytes", "noise": "turns the device's bytes to noise",
             "flip": "flips a bit in each of the device's frames"}
LED = 1 << 5  # PB5, the Uno's L LED: lit while the watchdog holds the outputs at 0
OC1 = ((avr_mod.OCR1AL, 7, 1), (avr_mod.OCR1BL, 5, 2))  # OCR1x, COM1x1 bit, PB pin
PHASE_CORRECT_TOP = {1: 0xFF, 2: 0x1FF, 3: 0x3FF}
FAST_TOP = {5: 0xFF, 6: 0x1FF, 7: 0x3FF}


def pwm_duty(mcu: avr_mod.Avr, channel: int) -> float:
    """Duty of OC1A (channel 0, pin 9) or OC1B (1, pin 10) from Timer1's registers: the PWM
    modes with a fixed or ICR1 TOP; an output not driven by the timer is the pin's level."""
    ocr_addr, com1, pin = OC1[channel]
    a, b = mcu.peek(avr_mod.TCCR1A), mcu.peek(avr_mod.TCCR1B)
    mode = (a & 3) | (b >> 1 & 0xC)
    icr = mcu.peek16(avr_mod.ICR1L)
    top = PHASE_CORRECT_TOP.get(mode) or FAST_TOP.get(mode) or \
        (icr if mode in (8, 10, 14) else 0)
    if a >> com1 & 1 and b & 7 and top:
        ocr = mcu.peek16(ocr_addr)
        if mode in FAST_TOP or mode == 14:
            duty = min(ocr + 1, top + 1) / (top + 1)
        else:
            duty = min(ocr, top) / top
        return 1.0 - duty if a >> (com1 - 1) & 1 else duty  # COM1x0: inverting
    ddr, port = mcu.peek(avr_mod.PORTB - 1), mcu.peek(avr_mod.PORTB)
    return float(bool(ddr & port & 1 << pin))  # an input pin: the filter's pull-down


class FirmwareEmulator:
    """The serial DAQ board as a whole: firmware, MCU, wire, front end and rig."""

    def __init__(self, cfg: SerialDriverConfig, emu: EmulatorConfig, n: int,
                 log: Log = stdout_log) -> None:
        fw = emu.firmware
        if len(fw.adc_channels) < n:
            raise ValueError(f"emulator.firmware.adc_channels lists "
                             f"{len(fw.adc_channels)} input(s), rig.tanks is {n}")
        self.cfg, self.fw, self.n, self.log = cfg, fw, n, log
        self.link = Path(emu.link or cfg.port)
        self.elf = Path(fw.elf) if fw.elf else avr_mod.ELF
        self.mcu: avr_mod.Avr | None = None
        self.rig = EmulatedRig(emu, n, log, time_fn=self._mcu_time)
        self._pty: PublishedPty | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._rng = random.Random(1)
        # the board's state, owned by the emulator thread
        self.filtered = [0.0] * n  # the RC filters' outputs, the amplifiers' inputs [V]
        self.outputs = [0.0] * n   # what the PWM duties ask of the pumps, settled [V]
        self._before = [0.0] * n
        self.led = False
        self.trips = 0
        self.zeroed_by: str | None = None
        self._ran = False
        self._rx = 0
        self._last_rx_t: float | None = None
        self._fault: str | None = None

    def _mcu_time(self) -> float:
        return self.mcu.cycle / self.fw.f_cpu_hz if self.mcu is not None else 0.0

    # ---- life cycle ---------------------------------------------------------------------------
    def start(self) -> str:
        """Load the ELF, publish the pty, run the MCU in a thread; returns the published path.
        OSError when the firmware or the harness is not built, or simavr refuses the ELF."""
        fw = self.fw
        why = avr_mod.missing() if self.elf == avr_mod.ELF else None
        if why is not None:
            raise OSError(why)
        try:  # simavr would wait on a FIFO there, or read /dev/zero without end
            with files.opened(self.elf, "firmware ELF", ELF_BYTES):
                pass
        except files.FileError as exc:
            raise OSError(str(exc)) from None
        try:
            self.mcu = avr_mod.Avr(self.elf, fw.mcu, fw.f_cpu_hz, fw.vcc_v, fw.avcc_v, fw.aref_v)
        except avr_mod.AvrError as exc:
            raise OSError(str(exc)) from None
        self._pty = PublishedPty(self.link)  # LinkError if the path is not ours to take
        name = self._pty.name
        self.mcu.attach(self._pty.master)
        self._thread = threading.Thread(target=self._serve, name="emu-firmware", daemon=True)
        self._thread.start()
        self.log(f"firmware {self.elf} on simavr ({fw.mcu} at {fw.f_cpu_hz / 1e6:g} MHz, "
                 f"AVCC {fw.avcc_v:g} V), UART0 on {name}, published at {self.link}; sensors "
                 f"{fw.sensor_v_per_cm:.4g} V/cm on ADC{fw.adc_channels[:self.n]}, pumps from "
                 f"OCR1A/OCR1B through RC {fw.filter_rc_s * 1e3:g} ms and x{fw.amp_gain:g}; ready")
        return str(self.link)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        if self.mcu is not None:
            self.mcu.attach(-1)
        if self._pty is not None:
            self._pty.close()
        self.log(self.summary())
        if self.mcu is not None and (self._thread is None or not self._thread.is_alive()):
            self.mcu.close()

    def _linked(self) -> bool:
        return self._pty is not None and self._pty.master >= 0

    def summary(self) -> str:
        state = (f"zeroed by {self.zeroed_by}" if self.zeroed_by else
                 "still on" if any(self.outputs) else "never on")
        s = self.mcu.stats() if self.mcu is not None else {}
        return (f"t={self.rig.now():.3f} stopped: {s.get('rx_bytes', 0)} bytes from the host, "
                f"{s.get('tx_bytes', 0)} to it, {self.trips} watchdog trip(s), pumps "
                f"{self.rig._fmt(self.outputs)} ({state}); the MCU fell behind the wall clock "
                f"by {s.get('max_lag_s', 0.0) * 1e3:.1f} ms at most")

    # ---- the MCU's thread ---------------------------------------------------------------------
    def _serve(self) -> None:
        mcu, step = self.mcu, max(1, round(self.fw.step_s * self.fw.f_cpu_hz))
        mcu.sync()
        target = mcu.cycle
        try:
            while not self._stop.is_set():
                self._couple()
                self._observe()
                self._apply_fault()
                target += step
                mcu.run_to(target)
        except avr_mod.AvrError as exc:
            self.log(f"t={self.rig.now():.3f} fault: {exc}; the board is dead")

    def _couple(self) -> None:
        """Sensors into the ADC, the PWM duties through the filter and amplifier to the pumps."""
        fw, mcu, rig = self.fw, self.mcu, self.rig
        for ch, h in zip(fw.adc_channels, rig.sample()):
            mcu.adc(ch, min(max(fw.sensor_offset_v + fw.sensor_v_per_cm * h, 0.0), fw.vcc_v))
        k = 1.0 - math.exp(-fw.step_s / fw.filter_rc_s)  # the RC filter over one step, exact
        pins = [fw.vcc_v * pwm_duty(mcu, i) for i in range(self.n)]  # mean pin voltages
        self.filtered = [v + (p - v) * k for v, p in zip(self.filtered, pins)]
        self.outputs = [min(fw.amp_gain * p, fw.amp_max_v) for p in pins]
        rig.drive([min(fw.amp_gain * v, fw.amp_max_v) for v in self.filtered])

    def _observe(self) -> None:
        """Log what a bench engineer would see: the first host bytes, the pumps starting, the
        outputs falling to 0 (by the host's W, or by the watchdog: the L LED), and why."""
        mcu, rig = self.mcu, self.rig
        t = rig.now()
        rx = mcu.rx_bytes
        if rx != self._rx:
            if not self._rx:
                rig.contact()
                self.log(f"t={t:.3f} first bytes from the host")
            self._rx, self._last_rx_t = rx, t
        led = bool(mcu.peek(avr_mod.PORTB) & LED)
        out = self.outputs
        if not self._ran and any(out):
            self._ran = True
            self.log(f"t={t:.3f} pumps on {rig._fmt(out)} ({self._registers()})")
        if self.zeroed_by is None and self._ran and not any(out):
            self.zeroed_by = "watchdog" if led else "host"
        elif any(out):
            self.zeroed_by = None
        if led and not self.led:
            self.trips += 1
            quiet = t - self._last_rx_t if self._last_rx_t is not None else math.nan
            self.log(f"t={t:.3f} watchdog: outputs zeroed by the firmware {quiet:.3f} s after "
                     f"the host's last byte ({self._registers()}, L LED on), pumps "
                     f"{rig._fmt(self._before)} -> {rig._fmt(out)}")
        elif self.led and not led:
            self.log(f"t={t:.3f} commands again after a watchdog trip (L LED off)")
        self.led = led
        self._before = list(out)

    def _registers(self) -> str:
        mcu = self.mcu
        return (f"OCR1A {mcu.peek16(avr_mod.OCR1AL)}, OCR1B {mcu.peek16(avr_mod.OCR1BL)}, "
                f"ICR1 {mcu.peek16(avr_mod.ICR1L)}")

    def _apply_fault(self) -> None:
        fault = self.rig.fault()
        if fault == self._fault:
            return
        t, was = self.rig.now(), self._fault
        self._fault = fault
        if was in LINE_FAULTS:
            self.mcu.line("pass")
            self.log(f"t={t:.3f} fault over: the wire carries the device's bytes again")
        if fault in LINE_FAULTS:
            self.mcu.line(LINE_FAULTS[fault])
            self.log(f"t={t:.3f} fault: the wire {LINE_SAYS[LINE_FAULTS[fault]]}")
        elif fault == "lost" and self._linked():
            self.log(f"t={t:.3f} fault: link lost (pty closed); the firmware runs on")
            self.mcu.attach(-1)
            self._pty.drop()  # the device vanishes; the path stays held
        elif fault == "burst" and self._linked():
            self.log(f"t={t:.3f} fault: one burst of garbage on the wire")
            os.write(self._pty.master, bytes(self._rng.randrange(0, 256) for _ in range(64)) + b"\n")
