// In-memory Hardware for the unit tests: a controllable clock, an input queue, captured frames.
#pragma once

#include <cstdint>
#include <deque>
#include <vector>

#include "teleimpedance/frame_codec.h"
#include "teleimpedance/hardware.h"

struct Frame {
  uint16_t id;
  std::vector<uint8_t> payload;
};

class FakeHardware : public teleimpedance::Hardware {
 public:
  uint32_t now = 1000;
  bool up = false;
  bool accept_connect = true;
  int connect_attempts = 0;
  int fail_next_read = 0;  // > 0: next read reports a closed stream
  std::deque<uint8_t> rx;
  std::vector<uint8_t> tx;  // everything written

  uint32_t millis() override { return now; }
  bool connected() override { return up; }
  bool connect() override {
    ++connect_attempts;
    up = accept_connect;
    return up;
  }
  void disconnect() override { up = false; }
  int read(uint8_t* buffer, size_t capacity) override {
    if (!up) return -1;
    if (fail_next_read > 0) {
      --fail_next_read;
      up = false;
      return -1;
    }
    size_t n = 0;
    while (n < capacity && !rx.empty()) {
      buffer[n++] = rx.front();
      rx.pop_front();
    }
    return static_cast<int>(n);
  }
  bool write(const uint8_t* data, size_t length) override {
    if (!up) return false;
    tx.insert(tx.end(), data, data + length);
    return true;
  }

  void send(uint16_t id, const std::vector<uint8_t>& payload) {
    std::vector<uint8_t> frame(payload.size() + teleimpedance::kFrameOverhead);
    const size_t n = teleimpedance::encodeFrame(id, payload.data(), payload.size(), frame.data(),
                                                frame.size());
    rx.insert(rx.end(), frame.begin(), frame.begin() + static_cast<long>(n));
  }
  void sendRaw(const std::vector<uint8_t>& bytes) { rx.insert(rx.end(), bytes.begin(), bytes.end()); }

  /// Parses and clears everything the device wrote.
  std::vector<Frame> takeFrames() {
    std::vector<Frame> out;
    teleimpedance::FrameParser parser(teleimpedance::FrameParser::kMaxPayload, 0);
    parser.setHandler(
        [](void* ctx, uint16_t id, const uint8_t* p, size_t n) {
          static_cast<std::vector<Frame>*>(ctx)->push_back(Frame{id, std::vector<uint8_t>(p, p + n)});
        },
        &out);
    parser.feed(tx.data(), tx.size(), 0);
    tx.clear();
    return out;
  }
};
