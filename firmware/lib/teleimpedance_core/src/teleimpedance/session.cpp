#include "teleimpedance/session.h"

#include "rosserial_msgs/Log.h"
#include "rosserial_msgs/TopicInfo.h"
#include "std_msgs/Time.h"

namespace teleimpedance {

DeviceSession::DeviceSession(Hardware& hardware, const SessionConfig& config)
    : hw_(hardware),
      config_(config),
      output_size_(config.output_size > kMaxOutput ? kMaxOutput : config.output_size),
      parser_(config.input_size, config.frame_timeout_ms) {
  parser_.setHandler(&DeviceSession::onFrame, this);
}

int DeviceSession::advertise(const char* topic, const char* type, const char* md5) {
  if (n_pubs_ >= kMaxPublishers) return -1;
  pubs_[n_pubs_] = Endpoint{topic, type, md5, nullptr, nullptr};
  return static_cast<int>(n_pubs_++);
}

int DeviceSession::subscribe(const char* topic, const char* type, const char* md5, Callback cb,
                             void* context) {
  if (n_subs_ >= kMaxSubscribers || cb == nullptr) return -1;
  subs_[n_subs_] = Endpoint{topic, type, md5, cb, context};
  return static_cast<int>(n_subs_++);
}

rosmsg::Time DeviceSession::now() {
  rosmsg::Time t;
  if (!synced_) return t;
  const uint32_t elapsed_ms = static_cast<uint32_t>(hw_.millis() - sync_device_ms_);
  const uint64_t ns = sync_host_ns_ + static_cast<uint64_t>(elapsed_ms) * 1000000ull;
  t.sec = static_cast<uint32_t>(ns / 1000000000ull);
  t.nsec = static_cast<uint32_t>(ns % 1000000000ull);
  return t;
}

bool DeviceSession::sendInPlace(uint16_t id, size_t n) {
  // The payload is already at out_ + 7: add the header and the checksum around it.
  if (!hw_.write(out_, frameInPlace(id, out_, n))) {
    ++stats_.write_errors;
    return false;
  }
  ++stats_.frames_out;
  return true;
}

bool DeviceSession::log(uint8_t level, const char* text) {
  if (!hw_.connected()) return false;
  rosserial_msgs::Log msg;
  msg.level = level;
  msg.msg = rosmsg::String(text);
  return send(kIdLog, msg);
}

void DeviceSession::requestTime(uint32_t now_ms) {
  std_msgs::Time request;  // content ignored by the host
  last_sync_request_ms_ = now_ms;
  time_outstanding_ = send(kIdTime, request);
}

void DeviceSession::announce(uint16_t frame_id, uint16_t topic_id, const Endpoint& ep,
                             size_t buffer_size) {
  rosserial_msgs::TopicInfo info;
  info.topic_id = topic_id;
  info.topic_name = rosmsg::String(ep.topic);
  info.message_type = rosmsg::String(ep.type);
  info.md5sum = rosmsg::String(ep.md5);
  info.buffer_size = static_cast<int32_t>(buffer_size);
  send(frame_id, info);
}

void DeviceSession::handleTopicRequest(uint32_t now_ms) {
  ++stats_.topic_requests;
  requestTime(now_ms);
  for (size_t i = 0; i < n_pubs_; ++i)
    announce(kIdPublisher, publisherId(static_cast<int>(i)), pubs_[i], output_size_);
  for (size_t i = 0; i < n_subs_; ++i)
    announce(kIdSubscriber, subscriberId(static_cast<int>(i)), subs_[i], parser_.maxPayload());
  configured_ = true;
  last_sync_ok_ms_ = now_ms;
  if (listener_) listener_->onConfigured();
}

void DeviceSession::handleTime(const uint8_t* payload, size_t length, uint32_t now_ms) {
  std_msgs::Time reply;
  if (!rosmsg::decode(reply, payload, length)) {
    ++stats_.bad_payloads;
    return;
  }
  const uint32_t rtt = time_outstanding_ ? static_cast<uint32_t>(now_ms - last_sync_request_ms_) : 0;
  time_outstanding_ = false;
  const uint64_t host_ns =
      static_cast<uint64_t>(reply.data.sec) * 1000000000ull + reply.data.nsec;
  // The reply was stamped about half a round trip ago.
  sync_host_ns_ = host_ns + static_cast<uint64_t>(rtt) * 500000ull;
  sync_device_ms_ = now_ms;
  synced_ = true;
  last_sync_ok_ms_ = now_ms;
  ++stats_.time_syncs;
  if (listener_) listener_->onTimeSync(reply.data, rtt);
}

void DeviceSession::onFrame(void* self, uint16_t id, const uint8_t* payload, size_t length) {
  static_cast<DeviceSession*>(self)->handleFrame(id, payload, length);
}

void DeviceSession::handleFrame(uint16_t id, const uint8_t* payload, size_t length) {
  last_rx_ms_ = now_ms_;
  if (id == kIdPublisher) {
    handleTopicRequest(now_ms_);
  } else if (id == kIdTime) {
    handleTime(payload, length, now_ms_);
  } else if (id == kIdTxStop) {
    ++stats_.tx_stops;
    if (configured_ && listener_) listener_->onUnconfigured("tx_stop");
    configured_ = false;
  } else if (id >= kFirstUserId && id < kFirstUserId + n_subs_) {
    const Endpoint& ep = subs_[id - kFirstUserId];
    if (!ep.cb(ep.context, payload, length)) ++stats_.bad_payloads;
  } else {
    // Parameter replies (we never ask), publisher ids, reserved ids: ignored.
    ++stats_.unknown_ids;
  }
}

void DeviceSession::connectionLost() {
  was_connected_ = false;
  configured_ = false;
  synced_ = false;
  time_outstanding_ = false;
  parser_.reset();
  ++stats_.disconnects;
  if (listener_) listener_->onConnection(false);
}

void DeviceSession::spinOnce() {
  now_ms_ = hw_.millis();
  if (!hw_.connected()) {
    if (was_connected_) connectionLost();
    if (!attempted_ ||
        static_cast<uint32_t>(now_ms_ - last_connect_attempt_ms_) >= config_.reconnect_period_ms) {
      attempted_ = true;
      last_connect_attempt_ms_ = now_ms_;
      if (hw_.connect()) {
        now_ms_ = hw_.millis();
        was_connected_ = true;
        configured_ = false;
        synced_ = false;
        parser_.reset();
        last_rx_ms_ = now_ms_;
        ++stats_.connects;
        if (listener_) listener_->onConnection(true);
      }
    }
    return;
  }
  if (!was_connected_) {  // connected by someone else (e.g. the hardware reconnected itself)
    was_connected_ = true;
    last_rx_ms_ = now_ms_;
    ++stats_.connects;
    if (listener_) listener_->onConnection(true);
  }
  // Read what is there, bounded so that one spin cannot starve the publisher.
  for (int round = 0; round < 16; ++round) {
    const int n = hw_.read(in_, sizeof(in_));
    if (n < 0) {
      hw_.disconnect();
      connectionLost();
      return;
    }
    if (n == 0) break;
    parser_.feed(in_, static_cast<size_t>(n), now_ms_);
  }
  parser_.poll(now_ms_);
  if (configured_) {
    if (static_cast<uint32_t>(now_ms_ - last_sync_ok_ms_) > config_.sync_timeout_ms) {
      configured_ = false;
      ++stats_.sync_lost;
      if (listener_) listener_->onUnconfigured("sync_timeout");
    } else if (static_cast<uint32_t>(now_ms_ - last_sync_request_ms_) >= config_.sync_period_ms) {
      requestTime(now_ms_);
    }
  }
  if (config_.idle_timeout_ms > 0 &&
      static_cast<uint32_t>(now_ms_ - last_rx_ms_) > config_.idle_timeout_ms) {
    ++stats_.idle_closes;
    hw_.disconnect();
    connectionLost();
  }
}

}  // namespace teleimpedance
