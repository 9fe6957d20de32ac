#include "teleimpedance/device.h"

namespace teleimpedance {

InterfaceDevice::InterfaceDevice(Hardware& hardware, SharedState& shared, const DeviceConfig& config)
    : hw_(hardware), shared_(shared), config_(config), session_(hardware, config.session) {
  session_.setListener(this);
  pub_state_ = session_.advertise<teleimpedance_msgs::InterfaceState>(config_.state_topic);
  sub_haptic_ = session_.subscribe(config_.haptic_topic, std_msgs::Float32::kType,
                                   std_msgs::Float32::kMd5, &InterfaceDevice::onHapticFrame, this);
  msg_.header.frame_id = rosmsg::String(config_.frame_id);
}

bool InterfaceDevice::onHapticFrame(void* self, const uint8_t* payload, size_t length) {
  auto* device = static_cast<InterfaceDevice*>(self);
  std_msgs::Float32 msg;
  if (!rosmsg::decode(msg, payload, length)) return false;  // wrong length: counted, ignored
  const uint32_t now = device->hw_.millis();
  device->link_.haptic = msg.data;  // sanitised by the HapticController on the UI side
  device->link_.haptic_ms = now;
  ++device->link_.haptic_count;
  if (device->listener_) device->listener_->onHaptic(msg.data, now);
  return true;
}

void InterfaceDevice::onConnection(bool up) {
  if (!up) {
    link_.haptic = 0.0f;  // no stale vibration after a drop
    ++link_.disconnects;
  }
  publish_armed_ = false;
  if (listener_) listener_->onConnection(up);
}

void InterfaceDevice::onConfigured() {
  if (listener_) listener_->onConfigured();
}

void InterfaceDevice::onUnconfigured(const char* reason) {
  if (listener_) listener_->onUnconfigured(reason);
}

void InterfaceDevice::onTimeSync(const rosmsg::Time& host, uint32_t rtt_ms) {
  if (listener_) listener_->onTimeSync(host, rtt_ms);
}

void InterfaceDevice::publishState(uint32_t now_ms) {
  const InterfaceInputs in = shared_.inputs();
  msg_.header.seq = seq_;
  msg_.header.stamp = session_.now();
  msg_.fsr_translational = in.fsr_translational;
  msg_.fsr_rotational = in.fsr_rotational;
  msg_.scaling = in.scaling;
  msg_.teleop_enabled = in.teleop_enabled;
  msg_.gripper_closed = in.gripper_closed;
  msg_.seq = seq_;
  msg_.battery = in.battery;
  if (session_.publish(pub_state_, msg_)) ++seq_;
  (void)now_ms;
}

void InterfaceDevice::step() {
  session_.spinOnce();
  const uint32_t now = hw_.millis();
  if (session_.configured()) {
    if (!publish_armed_) {
      publish_armed_ = true;
      next_publish_ms_ = now;
    }
    if (static_cast<int32_t>(now - next_publish_ms_) >= 0) {
      publishState(now);
      next_publish_ms_ += config_.publish_period_ms;
      // Behind by more than a period (a stall): skip ahead instead of bursting.
      if (static_cast<int32_t>(now - next_publish_ms_) >= static_cast<int32_t>(config_.publish_period_ms))
        next_publish_ms_ = now + config_.publish_period_ms;
    }
  } else {
    publish_armed_ = false;
  }
  updateSnapshot();
}

void InterfaceDevice::updateSnapshot() {
  link_.connected = session_.connected();
  link_.configured = session_.configured();
  link_.synced = session_.synced();
  link_.seq = seq_;
  shared_.setLink(link_);
}

}  // namespace teleimpedance
