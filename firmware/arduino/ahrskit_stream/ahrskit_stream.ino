// ahrskit_stream: stream raw MPU6050 / MPU9250 (+AK8963) samples in framed binary packets.
//
// Board: Arduino Nano / Uno (ATmega328P) or any Arduino core with Wire.
// Wiring (docs/devices.md): SDA A4, SCL A5, VCC 5V or 3.3V (per breakout), GND, AD0 -> GND.
// Protocol: docs/protocol.md, version 2 (frames: A5 5A type|0x80 length payload CRC-32 LE).
//
// At start: configure the chip (ranges, DLPF, SMPLRT_DIV), reach the AK8963 through the
// MPU's I2C bypass (INT_PIN_CFG 0x37 BYPASS_EN), read its fuse-ROM ASA, put it in 16-bit
// continuous mode 2 (100 Hz), then send a hello frame. Then one sample frame per data-ready
// of the MPU, and a stats frame once a second.
//
// Commands (one byte from the host): 'h' hello frame, 't' text mode (CSV lines for
// humans), 'b' binary mode. Compile with -DAHRSKIT_TEXT_MODE=1 to start in text mode.
//
// The sketch is plain C++ (no .ino prototype generation needed): firmware/host builds it
// with g++ against stub Arduino.h/Wire.h and an emulated MPU9250 for the tests.

#include <Arduino.h>
#include <Wire.h>

// ---- configuration (override with -D...) --------------------------------------------------
#ifndef AHRSKIT_BAUD
#define AHRSKIT_BAUD 115200
#endif
#ifndef AHRSKIT_GYRO_FS_SEL
#define AHRSKIT_GYRO_FS_SEL 1  // 0..3: +-250, 500, 1000, 2000 deg/s
#endif
#ifndef AHRSKIT_ACCEL_FS_SEL
#define AHRSKIT_ACCEL_FS_SEL 1  // 0..3: +-2, 4, 8, 16 g
#endif
#ifndef AHRSKIT_DLPF_CFG
#define AHRSKIT_DLPF_CFG 3  // gyro 41 Hz (MPU9250) / 42 Hz (MPU6050)
#endif
#ifndef AHRSKIT_SMPLRT_DIV
#define AHRSKIT_SMPLRT_DIV 9  // 1 kHz / (1 + 9) = 100 Hz
#endif
#ifndef AHRSKIT_TEXT_MODE
#define AHRSKIT_TEXT_MODE 0
#endif
#ifndef AHRSKIT_I2C_HZ
#define AHRSKIT_I2C_HZ 400000UL
#endif
#define AHRSKIT_WIRE_TIMEOUT_US 25000UL
#define AHRSKIT_FIRMWARE_VERSION 2
#define AHRSKIT_PROTOCOL_VERSION 2

// ---- protocol -----------------------------------------------------------------------------
#define SYNC0 0xA5
#define SYNC1 0x5A
#define TYPE_HELLO 0x81  // 0x80: a version-2 frame (CRC-32); 0x01..0x03 were version 1
#define TYPE_SAMPLE 0x82
#define TYPE_STATS 0x83
#define HELLO_LEN 22
#define SAMPLE_LEN 27
#define STATS_LEN 12
#define FLAG_HAS_MAG 0x01
#define FLAG_BOOT 0x02
#define STATUS_MAG_NEW 0x01
#define STATUS_MAG_OVERFLOW 0x02
#define STATUS_IMU_I2C_ERROR 0x04
#define STATUS_MAG_I2C_ERROR 0x08

// ---- registers ----------------------------------------------------------------------------
#define MPU_SMPLRT_DIV 0x19
#define MPU_CONFIG 0x1A
#define MPU_GYRO_CONFIG 0x1B
#define MPU_ACCEL_CONFIG 0x1C
#define MPU_ACCEL_CONFIG2 0x1D
#define MPU_INT_PIN_CFG 0x37
#define MPU_INT_ENABLE 0x38
#define MPU_INT_STATUS 0x3A
#define MPU_ACCEL_XOUT_H 0x3B
#define MPU_USER_CTRL 0x6A
#define MPU_PWR_MGMT_1 0x6B
#define MPU_WHO_AM_I 0x75
#define MPU_BYPASS_EN 0x02
#define MPU_DATA_RDY 0x01
#define WHO_AM_I_MPU6050 0x68

#define AK8963_ADDR 0x0C
#define AK_WIA 0x00
#define AK_ST1 0x02
#define AK_HXL 0x03
#define AK_CNTL1 0x0A
#define AK_ASAX 0x10
#define AK_WIA_VALUE 0x48
#define AK_POWER_DOWN 0x00
#define AK_FUSE_ROM 0x0F
#define AK_CONT2_16BIT 0x16
#define AK_ST1_DRDY 0x01
#define AK_ST2_HOFL 0x08

// ---- state --------------------------------------------------------------------------------
static uint8_t mpuAddr = 0;  // 0: no MPU found
static uint8_t whoAmI = 0;
static uint8_t magWia = 0;
static bool hasMag = false;
static uint8_t asa[3] = {128, 128, 128};
static uint16_t seqNo = 0;
static int16_t lastMag[3] = {0, 0, 0};
static uint32_t i2cErrors = 0;
static uint32_t i2cTimeouts = 0;
static uint32_t drdyMisses = 0;
static uint32_t lastSampleUs = 0;
static bool haveLastSample = false;
static uint32_t lastStatsUs = 0;
static uint32_t lastProbeUs = 0;
static bool textMode = AHRSKIT_TEXT_MODE;
static const uint32_t periodUs = 1000000UL / (1000UL / (1UL + AHRSKIT_SMPLRT_DIV));

// ---- CRC-32 (zlib / IEEE 802.3): reflected poly 0xEDB88320, init and final xor 0xFFFFFFFF --
// Bitwise (no 1 kB table in the Nano's 2 kB RAM): 35 bytes x 8 steps per frame, ~0.3 ms.
static uint32_t crc32Update(uint32_t crc, uint8_t b) {
  crc ^= b;
  for (uint8_t i = 0; i < 8; i++) {
    crc = (crc & 1UL) ? (crc >> 1) ^ 0xEDB88320UL : (crc >> 1);
  }
  return crc;
}

static void sendFrame(uint8_t type, const uint8_t *payload, uint8_t len) {
  uint8_t header[4] = {SYNC0, SYNC1, type, len};
  uint32_t crc = 0xFFFFFFFFUL;
  crc = crc32Update(crc, type);
  crc = crc32Update(crc, len);
  for (uint8_t i = 0; i < len; i++) crc = crc32Update(crc, payload[i]);
  crc ^= 0xFFFFFFFFUL;
  uint8_t tail[4];
  for (uint8_t i = 0; i < 4; i++) tail[i] = (uint8_t)(crc >> (8 * i));  // CRC little-endian
  Serial.write(header, 4);
  Serial.write(payload, len);
  Serial.write(tail, 4);
}

static void putU16(uint8_t *p, uint16_t v) {  // little-endian
  p[0] = (uint8_t)(v & 0xFF);
  p[1] = (uint8_t)(v >> 8);
}

static void putU32(uint8_t *p, uint32_t v) {
  for (uint8_t i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}

// ---- I2C with timeout accounting -----------------------------------------------------------
static void noteI2cError() {
  i2cErrors++;
#if defined(WIRE_HAS_TIMEOUT)
  if (Wire.getWireTimeoutFlag()) {  // the bus hung; Wire has reset the TWI hardware
    Wire.clearWireTimeoutFlag();
    i2cTimeouts++;
  }
#endif
}

static bool writeReg(uint8_t addr, uint8_t reg, uint8_t value) {
  Wire.beginTransmission(addr);
  Wire.write(reg);
  Wire.write(value);
  if (Wire.endTransmission() != 0) {
    noteI2cError();
    return false;
  }
  return true;
}

static bool readRegs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n) {
  Wire.beginTransmission(addr);
  Wire.write(reg);
  if (Wire.endTransmission(false) != 0) {  // repeated start
    noteI2cError();
    return false;
  }
  uint8_t got = Wire.requestFrom(addr, n);
  if (got != n) {
    while (Wire.available()) Wire.read();
    noteI2cError();
    return false;
  }
  for (uint8_t i = 0; i < n; i++) buf[i] = (uint8_t)Wire.read();
  return true;
}

static bool answers(uint8_t addr) {
  Wire.beginTransmission(addr);
  return Wire.endTransmission() == 0;
}

// ---- set-up of the chips -------------------------------------------------------------------
static bool findMpu() {
  const uint8_t candidates[2] = {0x68, 0x69};  // AD0 low, AD0 high
  for (uint8_t i = 0; i < 2; i++) {
    uint8_t who = 0;
    if (answers(candidates[i]) && readRegs(candidates[i], MPU_WHO_AM_I, &who, 1)) {
      mpuAddr = candidates[i];
      whoAmI = who;
      return true;
    }
  }
  mpuAddr = 0;
  whoAmI = 0;
  return false;
}

static void configureMpu() {
  writeReg(mpuAddr, MPU_PWR_MGMT_1, 0x80);  // device reset
  delay(100);
  writeReg(mpuAddr, MPU_PWR_MGMT_1, 0x01);  // wake, clock from the gyro PLL
  delay(10);
  writeReg(mpuAddr, MPU_SMPLRT_DIV, AHRSKIT_SMPLRT_DIV);
  writeReg(mpuAddr, MPU_CONFIG, AHRSKIT_DLPF_CFG);
  writeReg(mpuAddr, MPU_GYRO_CONFIG, AHRSKIT_GYRO_FS_SEL << 3);
  writeReg(mpuAddr, MPU_ACCEL_CONFIG, AHRSKIT_ACCEL_FS_SEL << 3);
  if (whoAmI != WHO_AM_I_MPU6050) {
    writeReg(mpuAddr, MPU_ACCEL_CONFIG2, AHRSKIT_DLPF_CFG);  // MPU6500 family only
  }
  writeReg(mpuAddr, MPU_USER_CTRL, 0x00);  // I2C master off (required by the bypass)
  writeReg(mpuAddr, MPU_INT_PIN_CFG, MPU_BYPASS_EN);
  writeReg(mpuAddr, MPU_INT_ENABLE, MPU_DATA_RDY);
}

static void configureMag() {
  hasMag = false;
  magWia = 0;
  uint8_t wia = 0;
  // Fake "MPU9250" boards (MPU6500 dies, WHO_AM_I 0x70/0x73/0x75) have no AK8963: no ACK.
  if (!answers(AK8963_ADDR) || !readRegs(AK8963_ADDR, AK_WIA, &wia, 1)) return;
  magWia = wia;
  if (wia != AK_WIA_VALUE) return;
  writeReg(AK8963_ADDR, AK_CNTL1, AK_POWER_DOWN);
  delay(10);
  writeReg(AK8963_ADDR, AK_CNTL1, AK_FUSE_ROM);  // fuse ROM access mode
  delay(10);
  if (!readRegs(AK8963_ADDR, AK_ASAX, asa, 3)) return;
  writeReg(AK8963_ADDR, AK_CNTL1, AK_POWER_DOWN);
  delay(10);
  if (!writeReg(AK8963_ADDR, AK_CNTL1, AK_CONT2_16BIT)) return;  // 16 bit, 100 Hz
  delay(10);
  hasMag = true;
}

static void configure() {
  if (!findMpu()) return;
  configureMpu();
  configureMag();
}

// ---- frames ---------------------------------------------------------------------------------
static void sendHello(bool boot) {
  if (textMode) {
    Serial.print("# ahrskit who_am_i=");
    Serial.print((unsigned int)whoAmI);
    Serial.print(" mag_wia=");
    Serial.print((unsigned int)magWia);
    Serial.print(" asa=");
    for (uint8_t i = 0; i < 3; i++) {
      Serial.print((unsigned int)asa[i]);
      Serial.print(i < 2 ? "," : "");
    }
    Serial.print(" gyro_dps=");
    Serial.print(250U << AHRSKIT_GYRO_FS_SEL);
    Serial.print(" accel_g=");
    Serial.print(2U << AHRSKIT_ACCEL_FS_SEL);
    Serial.print(" rate_hz=");
    Serial.println((unsigned int)(1000U / (1U + AHRSKIT_SMPLRT_DIV)));
    Serial.println("seq,t_us,ax,ay,az,gx,gy,gz,mx,my,mz,status");
    return;
  }
  uint8_t p[HELLO_LEN];
  p[0] = AHRSKIT_PROTOCOL_VERSION;
  p[1] = whoAmI;
  p[2] = mpuAddr;
  p[3] = magWia;
  p[4] = (hasMag ? FLAG_HAS_MAG : 0) | (boot ? FLAG_BOOT : 0);
  p[5] = asa[0];
  p[6] = asa[1];
  p[7] = asa[2];
  p[8] = AHRSKIT_GYRO_FS_SEL;
  p[9] = AHRSKIT_ACCEL_FS_SEL;
  p[10] = AHRSKIT_DLPF_CFG;
  p[11] = AHRSKIT_SMPLRT_DIV;
  p[12] = hasMag ? AK_CONT2_16BIT : 0;
  p[13] = 0;
  putU16(p + 14, (uint16_t)(1000U / (1U + AHRSKIT_SMPLRT_DIV)));
  putU16(p + 16, AHRSKIT_FIRMWARE_VERSION);
  putU16(p + 18, (uint16_t)AHRSKIT_WIRE_TIMEOUT_US);
  putU16(p + 20, seqNo);
  sendFrame(TYPE_HELLO, p, HELLO_LEN);
}

static void sendStats() {
  if (textMode) return;
  uint8_t p[STATS_LEN];
  putU32(p, i2cErrors);
  putU32(p + 4, i2cTimeouts);
  putU32(p + 8, drdyMisses);
  sendFrame(TYPE_STATS, p, STATS_LEN);
}

static void readMag(int16_t *mag, uint8_t *status) {
  uint8_t st1 = 0;
  if (!readRegs(AK8963_ADDR, AK_ST1, &st1, 1)) {
    *status |= STATUS_MAG_I2C_ERROR;
  } else if (st1 & AK_ST1_DRDY) {
    uint8_t b[7];  // HXL..HZH (little-endian), ST2: reading ST2 ends the measurement
    if (!readRegs(AK8963_ADDR, AK_HXL, b, 7)) {
      *status |= STATUS_MAG_I2C_ERROR;
    } else {
      int16_t m[3];
      for (uint8_t i = 0; i < 3; i++) m[i] = (int16_t)((uint16_t)b[2 * i] | ((uint16_t)b[2 * i + 1] << 8));
      *status |= STATUS_MAG_NEW;
      if (b[6] & AK_ST2_HOFL) {
        *status |= STATUS_MAG_OVERFLOW;  // values invalid; keep the last good ones
        for (uint8_t i = 0; i < 3; i++) mag[i] = m[i];
        return;
      }
      for (uint8_t i = 0; i < 3; i++) lastMag[i] = m[i];
    }
  }
  for (uint8_t i = 0; i < 3; i++) mag[i] = lastMag[i];
}

static void sendSample(uint32_t tUs, const int16_t *acc, int16_t temp, const int16_t *gyr,
                       const int16_t *mag, uint8_t status) {
  if (textMode) {
    Serial.print((unsigned int)seqNo);
    Serial.print(",");
    Serial.print((unsigned long)tUs);
    for (uint8_t i = 0; i < 3; i++) { Serial.print(","); Serial.print((int)acc[i]); }
    for (uint8_t i = 0; i < 3; i++) { Serial.print(","); Serial.print((int)gyr[i]); }
    for (uint8_t i = 0; i < 3; i++) { Serial.print(","); Serial.print((int)mag[i]); }
    Serial.print(",");
    Serial.println((unsigned int)status);
    return;
  }
  uint8_t p[SAMPLE_LEN];
  putU16(p, seqNo);
  putU32(p + 2, tUs);
  for (uint8_t i = 0; i < 3; i++) putU16(p + 6 + 2 * i, (uint16_t)acc[i]);
  putU16(p + 12, (uint16_t)temp);
  for (uint8_t i = 0; i < 3; i++) putU16(p + 14 + 2 * i, (uint16_t)gyr[i]);
  for (uint8_t i = 0; i < 3; i++) putU16(p + 20 + 2 * i, (uint16_t)mag[i]);
  p[26] = status;
  sendFrame(TYPE_SAMPLE, p, SAMPLE_LEN);
}

static void handleCommands() {
  while (Serial.available() > 0) {
    int c = Serial.read();
    if (c == 'h') sendHello(false);
    if (c == 't') { textMode = true; sendHello(false); }
    if (c == 'b') { textMode = false; sendHello(false); }
  }
}

// ---- Arduino entry points ---------------------------------------------------------------------
void setup() {
  Serial.begin(AHRSKIT_BAUD);
  Wire.begin();
  Wire.setClock(AHRSKIT_I2C_HZ);
#if defined(WIRE_HAS_TIMEOUT)
  Wire.setWireTimeout(AHRSKIT_WIRE_TIMEOUT_US, true);  // reset the bus instead of hanging
#endif
  configure();
  sendHello(true);
  lastStatsUs = micros();
  lastProbeUs = lastStatsUs;
}

void loop() {
  handleCommands();
  uint32_t now = micros();
  if (now - lastStatsUs >= 1000000UL) {
    lastStatsUs = now;
    sendStats();
  }
  if (mpuAddr == 0) {  // no chip: say so once a second, and look again
    if (now - lastProbeUs >= 1000000UL) {
      lastProbeUs = now;
      configure();
      sendHello(true);
    }
    return;
  }
  uint8_t intStatus = 0;
  if (!readRegs(mpuAddr, MPU_INT_STATUS, &intStatus, 1) || !(intStatus & MPU_DATA_RDY)) return;
  uint32_t tUs = micros();
  if (haveLastSample) {  // samples the loop was too slow to read: skip their numbers
    uint32_t gap = (tUs - lastSampleUs + periodUs / 2) / periodUs;
    if (gap > 1) {
      drdyMisses += gap - 1;
      seqNo += (uint16_t)(gap - 1);
    }
  }
  lastSampleUs = tUs;
  haveLastSample = true;
  uint8_t b[14];  // ACCEL_XOUT_H .. GYRO_ZOUT_L, big-endian: ax ay az temp gx gy gz
  int16_t acc[3] = {0, 0, 0}, gyr[3] = {0, 0, 0}, mag[3] = {0, 0, 0};
  int16_t temp = 0;
  uint8_t status = 0;
  if (readRegs(mpuAddr, MPU_ACCEL_XOUT_H, b, 14)) {
    for (uint8_t i = 0; i < 3; i++) {
      acc[i] = (int16_t)(((uint16_t)b[2 * i] << 8) | b[2 * i + 1]);
      gyr[i] = (int16_t)(((uint16_t)b[8 + 2 * i] << 8) | b[9 + 2 * i]);
    }
    temp = (int16_t)(((uint16_t)b[6] << 8) | b[7]);
  } else {
    status |= STATUS_IMU_I2C_ERROR;
  }
  if (hasMag) readMag(mag, &status);
  sendSample(tUs, acc, temp, gyr, mag, status);
  seqNo++;
}
