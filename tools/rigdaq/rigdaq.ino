// rigdaq: reference firmware of rigd's serial DAQ protocol (drivers/serial/PROTOCOL.md, v1)
// for an Arduino Uno (ATmega328P, 16 MHz). Level sensors on A0, A1: 10-bit ADC against AVCC,
// counts 0-1023. Pump commands on pins 9, 10: Timer1 phase-correct PWM with TOP = 4095
// (12 bits, 1.95 kHz), OCR1A / OCR1B = the W counts 0-4095, into an RC filter and the pump
// amplifiers. The L LED (pin 13) is lit while the watchdog holds the outputs at 0.
//
// How it is tested: tools/build_firmware.sh compiles this sketch (arduino-mk with Debian's
// avr-gcc and Arduino core) in set-up and in CI; `rigd emulate` with [driver.emulator.firmware]
// runs the compiled ELF on simavr (an emulated ATmega328P, UART0 on a pty, the ADC fed from the
// simulated rig, the pumps driven by OCR1A/OCR1B); tests/drivers/test_hil_drivers.py runs the HIL
// scenario against it, tests/drivers/test_hil_faults.py kills the daemon under it, tests/drivers/test_firmware.py
// checks its registers and the link faults, and tests/drivers/test_protocol.py is one conformance
// suite run against this firmware and the Python emulator alike.
// Flashing a real Uno, wiring and commissioning: docs/firmware.md.

#ifndef RIGDAQ_BAUD
#define RIGDAQ_BAUD 115200  // make -C tools/rigdaq BAUD=500000 builds a faster one (exact at 16 MHz)
#endif

const uint8_t N = 2;
const uint8_t AI_PIN[N] = {A0, A1};
const uint16_t PWM_TOP = 4095;
const unsigned long WATCHDOG_MS = 500;
const uint8_t MAX_LINE = 128;  // longest frame, '\n' included
const uint8_t MAX_FIELDS = 8;

char line[MAX_LINE];
uint8_t len = 0;
unsigned long lastWrite = 0;
bool tripped = false, started = false;

uint8_t xorsum(const char *s, uint8_t n) { uint8_t c = 0; while (n--) c ^= *s++; return c; }

int8_t hexval(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

bool parseCount(const char *s, uint16_t *out) {  // 1-5 decimal digits, nothing else
  uint8_t n = strlen(s);
  if (n == 0 || n > 5) return false;
  uint32_t v = 0;
  for (; *s; s++) {
    if (*s < '0' || *s > '9') return false;
    v = v * 10 + (*s - '0');
  }
  if (v > PWM_TOP) return false;
  *out = v;
  return true;
}

uint8_t split(char *s, char **f) {  // comma-separated fields, empty ones kept
  uint8_t n = 0;
  f[n++] = s;
  for (; *s; s++) {
    if (*s != ',') continue;
    *s = 0;
    if (n == MAX_FIELDS) return MAX_FIELDS + 1;
    f[n++] = s + 1;
  }
  return n;
}

void reply(const char *body) {
  char out[MAX_LINE + 8];
  snprintf(out, sizeof out, "$%s*%02X\n", body, xorsum(body, strlen(body)));
  Serial.write(out);
}

void setOutputs(uint16_t a, uint16_t b) { OCR1A = a; OCR1B = b; }

void setupPwm() {
  // Timer1 mode 10: phase-correct PWM, TOP = ICR1, no prescaler; non-inverting on OC1A (pin 9)
  // and OC1B (pin 10), so OCR = 0 holds the pin low and OCR = TOP holds it high.
  TCCR1A = 0;
  TCCR1B = 0;
  ICR1 = PWM_TOP;
  setOutputs(0, 0);
  TCCR1A = _BV(COM1A1) | _BV(COM1B1) | _BV(WGM11);
  TCCR1B = _BV(WGM13) | _BV(CS10);
  pinMode(9, OUTPUT);
  pinMode(10, OUTPUT);
}

void handle(char *frame, uint8_t n) {  // frame: the bytes after '$', without '\n'
  char body[MAX_LINE];
  char *star = strrchr(frame, '*');
  if (!star || frame + n - star != 3 || hexval(star[1]) < 0 || hexval(star[2]) < 0) {
    reply("E,-,FRM");
    return;
  }
  uint8_t blen = star - frame;
  if (xorsum(frame, blen) != (hexval(star[1]) << 4 | hexval(star[2]))) {
    reply("E,-,CHK");
    return;
  }
  frame[blen] = 0;
  char *f[MAX_FIELDS];
  uint8_t nf = split(frame, f);
  if (nf < 2 || nf > MAX_FIELDS) {
    reply("E,-,FRM");
    return;
  }
  const char *cmd = f[0], *seq = f[1];
  if (!strcmp(cmd, "I")) {
    snprintf(body, sizeof body, "I,%s,RIGDAQ,1,%d,%d", seq, N, N);
  } else if (!strcmp(cmd, "R")) {
    int a = analogRead(AI_PIN[0]), b = analogRead(AI_PIN[1]);
    snprintf(body, sizeof body, "D,%s,%X,%d,%d", seq, tripped ? 1 : 0, a, b);
  } else if (!strcmp(cmd, "W")) {
    uint16_t raw[N];
    bool ok = nf == 2 + N;
    for (uint8_t i = 0; ok && i < N; i++) ok = parseCount(f[2 + i], &raw[i]);
    if (!ok) {
      snprintf(body, sizeof body, "E,%s,ARG", seq);
      reply(body);
      return;
    }
    setOutputs(raw[0], raw[1]);
    snprintf(body, sizeof body, "A,%s,%X", seq, tripped ? 1 : 0);
    tripped = false;
    started = true;
    lastWrite = millis();
    digitalWrite(LED_BUILTIN, LOW);
  } else {
    snprintf(body, sizeof body, "E,%s,CMD", seq);
  }
  reply(body);
}

void setup() {
  setupPwm();  // outputs are 0 until the first W
  pinMode(LED_BUILTIN, OUTPUT);
  digitalWrite(LED_BUILTIN, LOW);
  Serial.begin(RIGDAQ_BAUD);
}

void loop() {
  while (Serial.available()) {
    char c = Serial.read();
    if (c == '$') { len = 0; continue; }  // a frame start resynchronises
    if (c == '\r') continue;
    if (c == '\n') { line[len] = 0; if (len) handle(line, len); len = 0; continue; }
    if (len < MAX_LINE - 2) line[len++] = c; else len = 0;  // too long: dropped
  }
  if (started && !tripped && millis() - lastWrite > WATCHDOG_MS) {  // the watchdog
    setOutputs(0, 0);
    tripped = true;
    digitalWrite(LED_BUILTIN, HIGH);
  }
}
