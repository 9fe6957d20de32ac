// The small hardware interface the portable core runs on: a clock and a byte stream.
// The firmware implements it with millis() and a WiFiClient (src/main.cpp), the host build with a
// POSIX TCP socket (host/posix_tcp_hardware.h), the unit tests with an in-memory fake.
#pragma once

#include <cstddef>
#include <cstdint>

namespace teleimpedance {

class Hardware {
 public:
  virtual ~Hardware() = default;
  /// Monotonic milliseconds (wraps at 2^32; all arithmetic on it is modular).
  virtual uint32_t millis() = 0;
  /// True while the byte stream is up.
  virtual bool connected() = 0;
  /// One connection attempt (may block for its own short timeout); true when connected.
  virtual bool connect() = 0;
  /// Closes the stream (the session calls it on a connection it gave up on).
  virtual void disconnect() = 0;
  /// Non-blocking read: returns the number of bytes read (0 = nothing now), or < 0 when the
  /// stream was closed by the peer or failed.
  virtual int read(uint8_t* buffer, size_t capacity) = 0;
  /// Writes one whole frame in one go (one send(): frames must not be split over time).
  /// Returns false when the stream failed.
  virtual bool write(const uint8_t* data, size_t length) = 0;
};

}  // namespace teleimpedance
