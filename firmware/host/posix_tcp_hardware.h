// Hardware over a POSIX TCP socket, for running the firmware core on a PC as a fake device.
#pragma once

#include <chrono>
#include <string>

#include "teleimpedance/hardware.h"

namespace teleimpedance {

class PosixTcpHardware : public Hardware {
 public:
  /// `connect_timeout_ms` bounds one connection attempt.
  PosixTcpHardware(std::string host, int port, int connect_timeout_ms = 500);
  ~PosixTcpHardware() override;

  uint32_t millis() override;
  bool connected() override { return fd_ >= 0; }
  bool connect() override;
  void disconnect() override;
  int read(uint8_t* buffer, size_t capacity) override;
  bool write(const uint8_t* data, size_t length) override;

 private:
  std::string host_;
  int port_;
  int connect_timeout_ms_;
  int fd_ = -1;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace teleimpedance
