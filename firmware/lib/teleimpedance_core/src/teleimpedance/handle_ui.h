// The UI/sensor task's logic, one tick at a time: touch -> UI state machine, FSR bursts -> filters,
// everything -> the SharedState inputs; the link snapshot -> haptic motor level and status.
//
// Safety: when the link to the host drops, teleop is switched off on the device, so that after a
// reconnection the operator has to switch it on again on purpose (the host re-clutches then).
#pragma once

#include <cstddef>
#include <cstdint>

#include "teleimpedance/device.h"
#include "teleimpedance/fsr_filter.h"
#include "teleimpedance/haptic.h"
#include "teleimpedance/ui.h"

namespace teleimpedance {

/// One tick's raw readings.
struct UiReadings {
  uint32_t now_ms = 0;
  bool touching = false;
  int x = 0, y = 0;                          // touch point [px]
  const uint16_t* fsr_translational = nullptr;  // burst of ADC samples [counts]
  size_t n_translational = 0;
  const uint16_t* fsr_rotational = nullptr;
  size_t n_rotational = 0;
  float battery = 0.0f;  // [V], 0 unknown
  bool wifi_up = true;
};

/// What the tick asks the hardware to do.
struct UiActions {
  uint8_t vibration = 0;  // motor level [0..255]
  bool redraw = false;    // the UI state or the link status changed
};

class HandleUi {
 public:
  HandleUi(SharedState& shared, const UiLayout& layout = UiLayout(), const UiConfig& ui = UiConfig(),
           const FsrFilterConfig& fsr = FsrFilterConfig(), const HapticConfig& haptic = HapticConfig());

  UiActions tick(const UiReadings& readings);

  const UiStateMachine& ui() const { return ui_; }
  UiStateMachine& ui() { return ui_; }
  uint16_t fsrTranslational() const { return fsr_t_.value(); }
  uint16_t fsrRotational() const { return fsr_r_.value(); }
  LinkStatus link() const { return status_; }
  float haptic(uint32_t now_ms) const { return haptic_.intensity(now_ms); }

 private:
  SharedState& shared_;
  UiStateMachine ui_;
  FsrFilter fsr_t_, fsr_r_;
  HapticController haptic_;
  uint32_t haptic_count_ = 0;
  uint32_t disconnects_ = 0;
  LinkStatus status_ = LinkStatus::kNoWifi;
};

}  // namespace teleimpedance
