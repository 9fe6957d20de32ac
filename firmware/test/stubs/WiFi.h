// Host stand-in (see Arduino.h): WiFi and WiFiClient as in Arduino-ESP32 2.0.x.
#pragma once
#include "Arduino.h"

typedef enum { WL_IDLE_STATUS = 0, WL_CONNECTED = 3, WL_DISCONNECTED = 6 } wl_status_t;
typedef enum { WIFI_OFF = 0, WIFI_STA = 1 } wifi_mode_t;

class WiFiClass {
 public:
  wl_status_t status();
  bool mode(wifi_mode_t mode);
  bool setSleep(bool enabled);
  bool setAutoReconnect(bool enabled);
  wl_status_t begin(const char* ssid, const char* passphrase = nullptr);
};
extern WiFiClass WiFi;

class WiFiClient {
 public:
  int connect(const char* host, uint16_t port, int32_t timeout_ms);
  uint8_t connected();
  int available();
  int read(uint8_t* buffer, size_t size);
  size_t write(const uint8_t* buffer, size_t size);
  void stop();
  int setNoDelay(bool nodelay);
};
