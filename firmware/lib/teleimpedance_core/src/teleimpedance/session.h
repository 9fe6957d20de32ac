// The device side of rosserial protocol v2 over a byte stream (what ros_lib's NodeHandle does,
// without its unchecked lengths and buffer overruns).
//
// - On the host's request topics (id 0): one time request, then one TopicInfo per publisher (id 0)
//   and per subscriber (id 1); the device is then configured. Until then it publishes nothing on
//   ids >= 100 (system frames, time and log, still go out).
// - Time: a request (id 10) every sync_period_ms while configured; the reply sets the offset so
//   that now() = host time + RTT/2 + time since the reply (upstream adds the whole RTT).
// - No time reply or topic request for sync_timeout_ms: unconfigured (like upstream, 11 s).
// - tx-stop (id 11): unconfigured.
// - Subscriber frames (id 100 + slot) reach their callback, which checks the payload length;
//   anything else is counted and ignored. Frames longer than the input buffer are rejected by the
//   parser, outgoing messages larger than the output buffer are refused before any byte is written.
// - Connection: reconnect every reconnect_period_ms while down; a connection on which the host has
//   said nothing valid for idle_timeout_ms is closed and reopened (half-open WiFi links).
#pragma once

#include <cstddef>
#include <cstdint>

#include "rosmsg/serialization.h"
#include "teleimpedance/frame_codec.h"
#include "teleimpedance/hardware.h"

namespace teleimpedance {

/// Endpoint ids, as the stock ros_lib assigns them (25 subscriber slots, then publishers).
constexpr uint16_t kIdPublisher = 0;
constexpr uint16_t kIdSubscriber = 1;
constexpr uint16_t kIdParameterRequest = 6;
constexpr uint16_t kIdLog = 7;
constexpr uint16_t kIdTime = 10;
constexpr uint16_t kIdTxStop = 11;
constexpr uint16_t kFirstUserId = 100;
constexpr uint16_t kSubscriberSlots = 25;

struct SessionConfig {
  uint32_t sync_period_ms = 2500;      // time request period while configured [ms]
  uint32_t sync_timeout_ms = 11000;    // unconfigure after this long without sync [ms]
  uint32_t frame_timeout_ms = 250;     // per-frame timeout of the parser [ms]
  uint32_t reconnect_period_ms = 1000; // between connection attempts [ms]
  uint32_t idle_timeout_ms = 15000;    // close a connection the host is silent on [ms]
  size_t input_size = 512;             // largest payload accepted from the host [bytes]
  size_t output_size = 512;            // largest frame sent, overhead included [bytes]
};

struct SessionStats {
  uint32_t connects = 0;
  uint32_t disconnects = 0;
  uint32_t topic_requests = 0;
  uint32_t time_syncs = 0;
  uint32_t sync_lost = 0;          // unconfigured by the sync timeout
  uint32_t tx_stops = 0;
  uint32_t frames_out = 0;
  uint32_t dropped_unconfigured = 0;  // publishes while not configured or not connected
  uint32_t dropped_too_large = 0;     // messages larger than the output buffer
  uint32_t write_errors = 0;
  uint32_t bad_payloads = 0;       // subscriber or time frames whose payload did not decode
  uint32_t unknown_ids = 0;
  uint32_t idle_closes = 0;
};

/// Notified of session events (optional).
class SessionListener {
 public:
  virtual ~SessionListener() = default;
  virtual void onConnection(bool /*up*/) {}
  virtual void onConfigured() {}
  /// Configured -> unconfigured: `reason` is "tx_stop" or "sync_timeout".
  virtual void onUnconfigured(const char* /*reason*/) {}
  /// A time reply arrived: the host's time and the measured round trip [ms].
  virtual void onTimeSync(const rosmsg::Time& /*host*/, uint32_t /*rtt_ms*/) {}
};

class DeviceSession {
 public:
  static constexpr size_t kMaxPublishers = 4;
  static constexpr size_t kMaxSubscribers = 4;
  static constexpr size_t kMaxOutput = 512;

  /// Decodes a subscriber payload; returns false when it is malformed (counted).
  using Callback = bool (*)(void* context, const uint8_t* payload, size_t length);

  DeviceSession(Hardware& hardware, const SessionConfig& config = SessionConfig());

  /// Declares a publisher; returns its handle (>= 0) or -1 when the slots are full.
  int advertise(const char* topic, const char* type, const char* md5);
  /// Declares a subscriber; returns its handle (>= 0) or -1 when the slots are full.
  int subscribe(const char* topic, const char* type, const char* md5, Callback cb, void* context);

  template <typename Msg>
  int advertise(const char* topic) {
    return advertise(topic, Msg::kType, Msg::kMd5);
  }

  /// Publishes `msg` on publisher `handle`. False when not configured, too large or write failed.
  template <typename Msg>
  bool publish(int handle, const Msg& msg) {
    if (handle < 0 || static_cast<size_t>(handle) >= n_pubs_) return false;
    if (!hw_.connected() || !configured_) {
      ++stats_.dropped_unconfigured;
      return false;
    }
    return send(publisherId(handle), msg);
  }

  /// A log line to rosout (id 7), sent when connected.
  bool log(uint8_t level, const char* text);

  /// Connection upkeep, reading and dispatching everything available, timers. Call often.
  void spinOnce();

  bool connected() { return hw_.connected(); }
  bool configured() const { return configured_; }
  /// True once a time reply arrived on this connection.
  bool synced() const { return synced_; }
  /// The host's time now (zero before the first sync).
  rosmsg::Time now();

  uint16_t publisherId(int handle) const {
    return static_cast<uint16_t>(kFirstUserId + kSubscriberSlots + handle);
  }
  uint16_t subscriberId(int handle) const { return static_cast<uint16_t>(kFirstUserId + handle); }

  void setListener(SessionListener* listener) { listener_ = listener; }
  const SessionStats& stats() const { return stats_; }
  const ParserStats& parserStats() const { return parser_.stats(); }
  const SessionConfig& config() const { return config_; }

 private:
  struct Endpoint {
    const char* topic = nullptr;
    const char* type = nullptr;
    const char* md5 = nullptr;
    Callback cb = nullptr;
    void* context = nullptr;
  };

  static void onFrame(void* self, uint16_t id, const uint8_t* payload, size_t length);
  void handleFrame(uint16_t id, const uint8_t* payload, size_t length);
  void handleTopicRequest(uint32_t now_ms);
  void handleTime(const uint8_t* payload, size_t length, uint32_t now_ms);
  void requestTime(uint32_t now_ms);
  void announce(uint16_t frame_id, uint16_t topic_id, const Endpoint& ep, size_t buffer_size);
  void connectionLost();
  bool sendInPlace(uint16_t id, size_t payload_length);

  template <typename Msg>
  bool send(uint16_t id, const Msg& msg) {
    size_t n = 0;
    if (!rosmsg::encode(msg, out_ + 7, output_size_ - kFrameOverhead, &n)) {
      ++stats_.dropped_too_large;
      return false;
    }
    return sendInPlace(id, n);
  }

  Hardware& hw_;
  SessionConfig config_;
  size_t output_size_;
  FrameParser parser_;
  Endpoint pubs_[kMaxPublishers];
  Endpoint subs_[kMaxSubscribers];
  size_t n_pubs_ = 0;
  size_t n_subs_ = 0;
  uint8_t out_[kMaxOutput];
  uint8_t in_[256];

  bool was_connected_ = false;
  bool configured_ = false;
  bool synced_ = false;
  bool time_outstanding_ = false;
  uint32_t now_ms_ = 0;
  uint32_t last_connect_attempt_ms_ = 0;
  bool attempted_ = false;
  uint32_t last_sync_ok_ms_ = 0;
  uint32_t last_sync_request_ms_ = 0;
  uint32_t last_rx_ms_ = 0;
  uint64_t sync_host_ns_ = 0;
  uint32_t sync_device_ms_ = 0;
  SessionListener* listener_ = nullptr;
  SessionStats stats_;
};

}  // namespace teleimpedance
