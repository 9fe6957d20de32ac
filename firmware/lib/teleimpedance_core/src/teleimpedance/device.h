// The device application: the rosserial session, InterfaceState at 100 Hz, the haptic subscriber.
//
// Threading: ONE task owns the InterfaceDevice (and so the session and the socket) and calls
// step() in a loop. The UI/sensor task never touches it: it writes the inputs into the SharedState
// and reads back the link status and the last haptic command, both under the SharedState's mutex.
#pragma once

#include <cstdint>
#include <mutex>

#include "std_msgs/Float32.h"
#include "teleimpedance/session.h"
#include "teleimpedance_msgs/InterfaceState.h"

namespace teleimpedance {

/// What the UI/sensor task reports (raw values for InterfaceState).
struct InterfaceInputs {
  uint16_t fsr_translational = 0;  // [counts]
  uint16_t fsr_rotational = 0;     // [counts]
  float scaling = 0.0f;            // slider [0..1]
  bool teleop_enabled = false;
  bool gripper_closed = false;
  float battery = 0.0f;  // [V], 0 unknown
};

/// What the ROS task reports back.
struct LinkSnapshot {
  bool connected = false;
  bool configured = false;
  bool synced = false;
  float haptic = 0.0f;          // last intensity received [0..1]
  uint32_t haptic_ms = 0;       // when (device clock) [ms]
  uint32_t haptic_count = 0;    // haptic messages received [1]
  uint32_t seq = 0;             // InterfaceState messages published [1]
  uint32_t disconnects = 0;     // connections lost so far [1]
};

/// The mutex-protected exchange between the two tasks (copies in and out, nothing shared).
class SharedState {
 public:
  void setInputs(const InterfaceInputs& in) {
    std::lock_guard<std::mutex> lock(mutex_);
    inputs_ = in;
  }
  InterfaceInputs inputs() {
    std::lock_guard<std::mutex> lock(mutex_);
    return inputs_;
  }
  void setLink(const LinkSnapshot& link) {
    std::lock_guard<std::mutex> lock(mutex_);
    link_ = link;
  }
  LinkSnapshot link() {
    std::lock_guard<std::mutex> lock(mutex_);
    return link_;
  }

 private:
  std::mutex mutex_;
  InterfaceInputs inputs_;
  LinkSnapshot link_;
};

struct DeviceConfig {
  uint32_t publish_period_ms = 10;  // InterfaceState period (100 Hz) [ms]
  const char* state_topic = "interface/state";
  const char* haptic_topic = "interface/haptic";
  const char* frame_id = "m5";  // InterfaceState header frame_id (as virtual_m5)
  SessionConfig session;
};

/// Events of the device for the host build / logging (optional).
class DeviceListener : public SessionListener {
 public:
  virtual void onHaptic(float /*intensity*/, uint32_t /*now_ms*/) {}
};

class InterfaceDevice : public SessionListener {
 public:
  InterfaceDevice(Hardware& hardware, SharedState& shared, const DeviceConfig& config = DeviceConfig());

  /// One iteration of the ROS task: spin the session, publish when due, update the snapshot.
  void step();

  void setListener(DeviceListener* listener) { listener_ = listener; }
  DeviceSession& session() { return session_; }
  uint32_t published() const { return seq_; }
  /// The last message published (for tests).
  const teleimpedance_msgs::InterfaceState& lastState() const { return msg_; }

  void onConnection(bool up) override;
  void onConfigured() override;
  void onUnconfigured(const char* reason) override;
  void onTimeSync(const rosmsg::Time& host, uint32_t rtt_ms) override;

 private:
  static bool onHapticFrame(void* self, const uint8_t* payload, size_t length);
  void publishState(uint32_t now_ms);
  void updateSnapshot();

  Hardware& hw_;
  SharedState& shared_;
  DeviceConfig config_;
  DeviceSession session_;
  int pub_state_ = -1;
  int sub_haptic_ = -1;
  teleimpedance_msgs::InterfaceState msg_;
  uint32_t seq_ = 0;
  uint32_t next_publish_ms_ = 0;
  bool publish_armed_ = false;
  LinkSnapshot link_;
  DeviceListener* listener_ = nullptr;
};

}  // namespace teleimpedance
