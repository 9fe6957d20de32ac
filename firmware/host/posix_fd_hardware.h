// Hardware over an already open file descriptor (a serial line or a pseudo-terminal), for running
// the firmware core on a PC against m5_bridge's serial transport.
#pragma once

#include <chrono>

#include "teleimpedance/hardware.h"

namespace teleimpedance {

class PosixFdHardware : public Hardware {
 public:
  /// `fd` stays owned by the caller; it is switched to non-blocking mode.
  explicit PosixFdHardware(int fd);

  uint32_t millis() override;
  /// A serial line has no connection: "up" until a read fails, then up again on connect().
  bool connected() override { return up_; }
  bool connect() override;
  void disconnect() override { up_ = false; }
  int read(uint8_t* buffer, size_t capacity) override;
  bool write(const uint8_t* data, size_t length) override;

 private:
  int fd_;
  bool up_ = false;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace teleimpedance
