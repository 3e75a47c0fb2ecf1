// animesh puppet rig, protocol v1 (docs/rig-protocol.md): reads N potentiometers on analog pins
// and streams them as COBS-framed DATA packets with a CRC-16/CCITT-FALSE, plus a HELLO that
// describes the joints. Edit JOINTS and HELLO_JSON for your rig.
#include <Arduino.h>

const uint8_t PINS[] = {A0, A1, A2, A3};
const uint8_t N = sizeof(PINS);
const uint16_t RATE_HZ = 100;

// One entry per pin, in the same order. Offsets in metres from the parent joint.
const char HELLO_JSON[] =
  "{\"name\":\"arduino rig\",\"joints\":["
  "{\"name\":\"base\",\"parent\":-1,\"offset\":[0,0,0],\"axis\":[0,1,0],\"raw_min\":0,\"raw_max\":1023,\"min_deg\":-135,\"max_deg\":135},"
  "{\"name\":\"neck\",\"parent\":0,\"offset\":[0,0.06,0],\"axis\":[1,0,0],\"raw_min\":0,\"raw_max\":1023,\"min_deg\":-90,\"max_deg\":90},"
  "{\"name\":\"head\",\"parent\":1,\"offset\":[0,0.05,0],\"axis\":[0,0,1],\"raw_min\":0,\"raw_max\":1023,\"min_deg\":-60,\"max_deg\":60},"
  "{\"name\":\"jaw\",\"parent\":2,\"offset\":[0,0.02,0.03],\"axis\":[1,0,0],\"raw_min\":0,\"raw_max\":1023,\"min_deg\":0,\"max_deg\":40}"
  "]}";

enum { HELLO = 1, DATA = 2, REQUEST_HELLO = 3 };
static uint16_t seq = 0;
static uint8_t pkt[600];      // decoded packet
static uint8_t enc[610];      // COBS-encoded packet
static uint8_t rx[64];        // bytes from the host, up to a 0x00
static uint8_t rxLen = 0;

uint16_t crc16(const uint8_t *d, size_t n) {
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; i++) {
    crc ^= (uint16_t)d[i] << 8;
    for (uint8_t b = 0; b < 8; b++) crc = (crc & 0x8000) ? (crc << 1) ^ 0x1021 : crc << 1;
  }
  return crc;
}

size_t cobsEncode(const uint8_t *in, size_t n, uint8_t *out) {
  size_t code_at = 0, o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; i++) {
    if (in[i] == 0) {
      out[code_at] = code; code_at = o++; code = 1;
    } else {
      out[o++] = in[i];
      if (++code == 0xFF) { out[code_at] = code; code_at = o++; code = 1; }
    }
  }
  out[code_at] = code;
  return o;
}

size_t cobsDecode(const uint8_t *in, size_t n, uint8_t *out) {
  size_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = in[i++];
    if (code == 0 || i + code - 1 > n) return 0;
    for (uint8_t k = 1; k < code; k++) out[o++] = in[i++];
    if (code != 0xFF && i < n) out[o++] = 0;
  }
  return o;
}

void sendPacket(uint8_t type, const uint8_t *payload, size_t n) {
  pkt[0] = 1; pkt[1] = type; pkt[2] = seq & 0xFF; pkt[3] = seq >> 8;
  seq++;
  memcpy(pkt + 4, payload, n);
  uint16_t crc = crc16(pkt, 4 + n);
  pkt[4 + n] = crc & 0xFF; pkt[5 + n] = crc >> 8;
  size_t m = cobsEncode(pkt, 6 + n, enc);
  enc[m++] = 0x00;
  Serial.write(enc, m);
}

void sendHello() { sendPacket(HELLO, (const uint8_t *)HELLO_JSON, strlen(HELLO_JSON)); }

void setup() {
  Serial.begin(115200);
  sendHello();
}

void loop() {
  static uint32_t nextData = 0, nextHello = 1000000UL;
  uint32_t now = micros();
  while (Serial.available()) {
    uint8_t b = Serial.read();
    if (b != 0) { if (rxLen < sizeof(rx)) rx[rxLen++] = b; continue; }
    uint8_t dec[64];
    size_t n = cobsDecode(rx, rxLen, dec);
    rxLen = 0;
    if (n >= 6 && dec[0] == 1 && crc16(dec, n - 2) == (dec[n - 2] | (dec[n - 1] << 8)) && dec[1] == REQUEST_HELLO)
      nextHello = now;  // answer at once
  }
  if ((int32_t)(now - nextHello) >= 0) { sendHello(); nextHello = now + 1000000UL; }
  if ((int32_t)(now - nextData) >= 0) {
    nextData += 1000000UL / RATE_HZ;
    uint8_t payload[4 + 2 * N];
    memcpy(payload, &now, 4);  // AVR and ARM are little-endian
    for (uint8_t i = 0; i < N; i++) {
      uint16_t v = analogRead(PINS[i]);
      payload[4 + 2 * i] = v & 0xFF; payload[5 + 2 * i] = v >> 8;
    }
    sendPacket(DATA, payload, sizeof(payload));
  }
}
