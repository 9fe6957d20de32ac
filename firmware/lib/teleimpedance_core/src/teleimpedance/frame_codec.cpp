#include "teleimpedance/frame_codec.h"

#include <cstring>

namespace teleimpedance {

size_t encodeFrame(uint16_t topic_id, const uint8_t* payload, size_t length, uint8_t* out,
                   size_t cap) {
  if (length > 0xFFFF || cap < kFrameOverhead || length > cap - kFrameOverhead) return 0;
  if (length > 0) std::memmove(out + 7, payload, length);
  return frameInPlace(topic_id, out, length);
}

size_t frameInPlace(uint16_t topic_id, uint8_t* frame, size_t length) {
  const uint8_t len_lo = static_cast<uint8_t>(length & 0xFF);
  const uint8_t len_hi = static_cast<uint8_t>(length >> 8);
  const uint8_t id_lo = static_cast<uint8_t>(topic_id & 0xFF);
  const uint8_t id_hi = static_cast<uint8_t>(topic_id >> 8);
  frame[0] = kSyncFlag;
  frame[1] = kProtocolV2;
  frame[2] = len_lo;
  frame[3] = len_hi;
  frame[4] = static_cast<uint8_t>(255 - ((len_lo + len_hi) % 256));
  frame[5] = id_lo;
  frame[6] = id_hi;
  unsigned sum = id_lo + id_hi;
  for (size_t i = 0; i < length; ++i) sum += frame[7 + i];
  frame[7 + length] = static_cast<uint8_t>(255 - (sum % 256));
  return length + kFrameOverhead;
}

FrameParser::FrameParser(size_t max_payload, uint32_t timeout_ms)
    : max_payload_(max_payload > kMaxPayload ? kMaxPayload : max_payload), timeout_ms_(timeout_ms) {}

void FrameParser::reset() { len_ = 0; }

void FrameParser::dropFront(size_t n) {
  if (n >= len_) {
    len_ = 0;
    return;
  }
  std::memmove(buf_, buf_ + n, len_ - n);
  len_ -= n;
}

void FrameParser::failAndRescan() {
  // Drop the failed start byte, then everything up to the next 0xFF (a possible frame start).
  size_t skip = 1;
  while (skip < len_ && buf_[skip] != kSyncFlag) ++skip;
  stats_.garbage_bytes += static_cast<uint32_t>(skip - 1);
  dropFront(skip);
}

void FrameParser::feed(const uint8_t* data, size_t length, uint32_t now_ms) {
  poll(now_ms);
  size_t i = 0;
  while (i < length) {
    if (len_ == 0) {
      // Fast skip of garbage between frames.
      while (i < length && data[i] != kSyncFlag) {
        ++stats_.garbage_bytes;
        ++i;
      }
      if (i == length) break;
      frame_start_ms_ = now_ms;
    }
    // Copy as much as fits; process() always leaves room (a full buffer is a complete frame).
    const size_t room = sizeof(buf_) - len_;
    size_t n = length - i;
    if (n > room) n = room;
    std::memcpy(buf_ + len_, data + i, n);
    len_ += n;
    i += n;
    process(now_ms);
  }
}

void FrameParser::poll(uint32_t now_ms) {
  if (len_ > 0 && timeout_ms_ > 0 && static_cast<uint32_t>(now_ms - frame_start_ms_) > timeout_ms_) {
    ++stats_.timeouts;
    failAndRescan();
    frame_start_ms_ = now_ms;
    process(now_ms);
  }
}

void FrameParser::process(uint32_t now_ms) {
  while (len_ > 0) {
    if (buf_[0] != kSyncFlag) {
      size_t skip = 0;
      while (skip < len_ && buf_[skip] != kSyncFlag) ++skip;
      stats_.garbage_bytes += static_cast<uint32_t>(skip);
      dropFront(skip);
      frame_start_ms_ = now_ms;
      continue;
    }
    if (len_ < 2) return;
    if (buf_[1] != kProtocolV2) {
      ++stats_.bad_version;
      failAndRescan();
      frame_start_ms_ = now_ms;
      continue;
    }
    if (len_ < 5) return;
    if ((buf_[2] + buf_[3] + buf_[4]) % 256 != 255) {
      ++stats_.bad_length_checksum;
      failAndRescan();
      frame_start_ms_ = now_ms;
      continue;
    }
    const size_t n = static_cast<size_t>(buf_[2]) | (static_cast<size_t>(buf_[3]) << 8);
    if (n > max_payload_) {
      ++stats_.oversized;
      failAndRescan();
      frame_start_ms_ = now_ms;
      continue;
    }
    if (len_ < n + kFrameOverhead) return;
    unsigned sum = buf_[5] + buf_[6];
    for (size_t k = 0; k < n; ++k) sum += buf_[7 + k];
    if ((sum + buf_[7 + n]) % 256 != 255) {
      ++stats_.bad_checksum;
      failAndRescan();
      frame_start_ms_ = now_ms;
      continue;
    }
    ++stats_.frames;
    const uint16_t id = static_cast<uint16_t>(buf_[5] | (buf_[6] << 8));
    if (handler_) handler_(context_, id, buf_ + 7, n);
    dropFront(n + kFrameOverhead);
    frame_start_ms_ = now_ms;
  }
}

}  // namespace teleimpedance
