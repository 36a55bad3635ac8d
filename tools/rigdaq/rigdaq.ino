// rigdaq: reference firmware of rigd's serial DAQ protocol (drivers/serial/PROTOCOL.md, v1)
// for an Arduino-class board: 2 analog inputs (level sensors on A0, A1, 10-bit ADC, counts
// 0-1023) and 2 pump outputs (PWM on pins 9, 10 into an RC filter + amplifier, counts 0-4095
// mapped to the PWM duty). Not compiled here (no toolchain on the CI machines); the same
// protocol is exercised by drivers/emulators/serial_daq.py in the HIL tests.

const uint8_t N = 2;
const uint8_t AI_PIN[N] = {A0, A1};
const uint8_t AO_PIN[N] = {9, 10};
const unsigned long WATCHDOG_MS = 500;
const uint8_t MAX_LINE = 128;

char line[MAX_LINE];
uint8_t len = 0;
unsigned long lastWrite = 0;
bool tripped = false, started = false;

uint8_t xorsum(const char *s, uint8_t n) { uint8_t c = 0; while (n--) c ^= *s++; return c; }

void reply(const char *body) {
  char out[MAX_LINE + 8];
  uint8_t n = strlen(body);
  snprintf(out, sizeof out, "$%s*%02X\n", body, xorsum(body, n));
  Serial.write(out);
}

void setOutputs(const long *raw) {
  for (uint8_t i = 0; i < N; i++) analogWrite(AO_PIN[i], map(raw[i], 0, 4095, 0, 255));
}

void handle(char *frame, uint8_t n) {        // frame: bytes after '$', without '\n'
  char body[MAX_LINE];
  char *star = strrchr(frame, '*');
  if (!star || frame + n - star != 3) { reply("E,-,FRM"); return; }
  uint8_t blen = star - frame;
  if (xorsum(frame, blen) != strtoul(star + 1, NULL, 16)) { reply("E,-,CHK"); return; }
  frame[blen] = 0;
  char *cmd = strtok(frame, ","), *seq = strtok(NULL, ",");
  if (!cmd || !seq) { reply("E,-,FRM"); return; }
  if (!strcmp(cmd, "I")) {
    snprintf(body, sizeof body, "I,%s,RIGDAQ,1,%d,%d", seq, N, N);
  } else if (!strcmp(cmd, "R")) {
    int a = analogRead(AI_PIN[0]), b = analogRead(AI_PIN[1]);
    snprintf(body, sizeof body, "D,%s,%X,%d,%d", seq, tripped ? 1 : 0, a, b);
  } else if (!strcmp(cmd, "W")) {
    long raw[N];
    for (uint8_t i = 0; i < N; i++) {
      char *v = strtok(NULL, ",");
      if (!v) { snprintf(body, sizeof body, "E,%s,ARG", seq); reply(body); return; }
      raw[i] = atol(v);
      if (raw[i] < 0 || raw[i] > 65535) { snprintf(body, sizeof body, "E,%s,ARG", seq); reply(body); return; }
    }
    setOutputs(raw);
    snprintf(body, sizeof body, "A,%s,%X", seq, tripped ? 1 : 0);
    tripped = false; started = true; lastWrite = millis();
  } else {
    snprintf(body, sizeof body, "E,%s,CMD", seq);
  }
  reply(body);
}

void setup() {
  Serial.begin(115200);
  const long zero[N] = {0, 0};
  setOutputs(zero);                          // outputs are 0 until the first W
}

void loop() {
  while (Serial.available()) {
    char c = Serial.read();
    if (c == '$') { len = 0; continue; }     // a frame start resynchronises
    if (c == '\r') continue;
    if (c == '\n') { line[len] = 0; if (len) handle(line, len); len = 0; continue; }
    if (len < MAX_LINE - 1) line[len++] = c; else len = 0;
  }
  if (started && !tripped && millis() - lastWrite > WATCHDOG_MS) {   // the watchdog
    const long zero[N] = {0, 0};
    setOutputs(zero);
    tripped = true;
  }
}
