// rosserial protocol v2 framing: encoder and a byte-stream parser that never overflows its buffer.
//
// Frame: 0xFF, 0xFE (v2), payload length N (uint16 LE), length checksum 255 - (len_lo + len_hi) % 256,
// topic id (uint16 LE), N payload bytes, message checksum 255 - (id_lo + id_hi + sum(payload)) % 256.
#pragma once

#include <cstddef>
#include <cstdint>

namespace teleimpedance {

constexpr uint8_t kSyncFlag = 0xFF;
constexpr uint8_t kProtocolV2 = 0xFE;
constexpr size_t kFrameOverhead = 8;  // bytes around the payload

/// Writes one frame into `out` (capacity `cap`). Returns the frame size, or 0 if it does not fit
/// (then nothing valid was written) or the payload exceeds the 16-bit length field.
size_t encodeFrame(uint16_t topic_id, const uint8_t* payload, size_t length, uint8_t* out, size_t cap);

/// Frames a payload already serialised at `frame + 7` (`length` bytes, the buffer holds at least
/// `length + kFrameOverhead`): writes the header before it and the checksum after it. Returns the
/// frame size. Callers check the 16-bit length limit.
size_t frameInPlace(uint16_t topic_id, uint8_t* frame, size_t length);

/// Counters of what the parser saw [frames or bytes].
struct ParserStats {
  uint32_t frames = 0;            // valid frames delivered
  uint32_t garbage_bytes = 0;     // bytes skipped while looking for a frame start
  uint32_t bad_version = 0;       // 0xFF followed by something other than 0xFE
  uint32_t bad_length_checksum = 0;
  uint32_t oversized = 0;         // length field larger than the payload capacity
  uint32_t bad_checksum = 0;      // message checksum wrong
  uint32_t timeouts = 0;          // frame still incomplete after the per-frame timeout
};

/// Parses frames out of a byte stream that may split or join them anywhere.
///
/// After any failure it rescans from the next 0xFF after the failed frame's start (that byte may
/// begin a real frame). The length checksum is checked before the length is trusted, and a length
/// above the payload capacity is rejected, so the buffer never overflows. A frame that stays
/// incomplete longer than the per-frame timeout is dropped (on the next feed or poll).
class FrameParser {
 public:
  /// Largest payload this parser accepts [bytes]; its buffer holds one frame of that size.
  static constexpr size_t kMaxPayload = 512;

  /// Called for each valid frame; `payload` is valid only during the call.
  using Handler = void (*)(void* context, uint16_t topic_id, const uint8_t* payload, size_t length);

  /// `max_payload` (<= kMaxPayload) bounds the accepted length; `timeout_ms` is the per-frame
  /// timeout (0 disables it).
  FrameParser(size_t max_payload = kMaxPayload, uint32_t timeout_ms = 250);

  void setHandler(Handler handler, void* context) {
    handler_ = handler;
    context_ = context;
  }

  /// Feeds bytes received at time `now_ms`; calls the handler for every complete valid frame.
  void feed(const uint8_t* data, size_t length, uint32_t now_ms);

  /// Applies the per-frame timeout without new bytes.
  void poll(uint32_t now_ms);

  /// Forgets any partial frame (e.g. on a new connection).
  void reset();

  const ParserStats& stats() const { return stats_; }
  size_t maxPayload() const { return max_payload_; }
  /// Bytes of the current partial frame held in the buffer.
  size_t pending() const { return len_; }

 private:
  void process(uint32_t now_ms);
  void dropFront(size_t n);
  void failAndRescan();

  uint8_t buf_[kMaxPayload + kFrameOverhead];
  size_t len_ = 0;
  size_t max_payload_;
  uint32_t timeout_ms_;
  uint32_t frame_start_ms_ = 0;
  Handler handler_ = nullptr;
  void* context_ = nullptr;
  ParserStats stats_;
};

}  // namespace teleimpedance
