# rigdaq built with the system's AVR toolchain (Debian: gcc-avr avr-libc arduino-core-avr
# arduino-mk); tools/build_firmware.sh runs it from set-up. Output: build/firmware/rigdaq.elf
# (simavr loads it) and rigdaq.hex (avrdude flashes it, docs/firmware.md). BAUD picks the UART
# rate (115200; 250000, 500000, 1000000 are exact at 16 MHz): give it its own OBJDIR.
BOARD_TAG    = uno
ARDUINO_DIR ?= /usr/share/arduino
ARDMK_DIR   ?= /usr/share/arduino
TARGET       = rigdaq
OBJDIR      ?= $(abspath ../../build/firmware)
# Debian's Arduino core: WString.cpp uses DECIMAL_DIG, which avr-libc's float.h lacks
CPPFLAGS    += -DDECIMAL_DIG=17
BAUD        ?= 115200
CPPFLAGS    += -DRIGDAQ_BAUD=$(BAUD)
include $(ARDMK_DIR)/Arduino.mk
