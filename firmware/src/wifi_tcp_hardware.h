// teleimpedance::Hardware over the ESP32's WiFiClient (used by the ROS task only).
#pragma once

#include <WiFi.h>

#include "teleimpedance/hardware.h"

class WifiTcpHardware : public teleimpedance::Hardware {
 public:
  /// `host` (address or name) must outlive this object.
  WifiTcpHardware(const char* host, uint16_t port, int32_t connect_timeout_ms = 500)
      : host_(host), port_(port), timeout_ms_(connect_timeout_ms) {}

  uint32_t millis() override { return ::millis(); }
  bool connected() override { return client_.connected(); }
  bool connect() override;
  void disconnect() override { client_.stop(); }
  int read(uint8_t* buffer, size_t capacity) override;
  bool write(const uint8_t* data, size_t length) override;

 private:
  WiFiClient client_;
  const char* host_;
  uint16_t port_;
  int32_t timeout_ms_;
};
