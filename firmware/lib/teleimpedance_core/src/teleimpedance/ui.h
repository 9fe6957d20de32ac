// The touch UI as a state machine, independent of the display library (320 x 240 screen).
//
// Layout (px): status line on top (connection, battery), two vertical stiffness bars on the left
// (translational, rotational FSR level), the motion-scaling slider across the middle, and two big
// toggle buttons at the bottom: gripper (open/closed) and teleop (off/on).
//
// Touch rules: the widget under the first touch point is captured until release. A button toggles
// on release, only if the finger is still on it, the press lasted at least min_press_ms (touch
// bounce) and the same button did not toggle in the last guard_ms. The slider follows the finger
// while captured (also when it slides off the track) with a detent at 1:1.
#pragma once

#include <cstdint>

#include "teleimpedance/scaling.h"

namespace teleimpedance {

struct Rect {
  int16_t x = 0, y = 0, w = 0, h = 0;
  bool contains(int px, int py) const { return px >= x && px < x + w && py >= y && py < y + h; }
};

struct UiLayout {
  Rect status{0, 0, 320, 24};
  Rect bar_translational{8, 32, 40, 120};
  Rect bar_rotational{56, 32, 40, 120};
  Rect slider{108, 70, 204, 56};  // touch area of the slider
  int16_t knob_radius = 14;       // the knob centre travels [x + r, x + w - r]
  Rect gripper{8, 164, 148, 70};
  Rect teleop{164, 164, 148, 70};
  int sliderX0() const { return slider.x + knob_radius; }
  int sliderX1() const { return slider.x + slider.w - knob_radius; }
};

struct UiConfig {
  uint32_t min_press_ms = 30;   // shorter touches are bounce [ms]
  uint32_t guard_ms = 300;      // no second toggle of a button within this [ms]
  float detent_width = 0.02f;   // slider snap width around 1:1 [1]
  float initial_slider = -1.0f; // initial position; < 0 means the 1:1 position
  ScalingRange scaling;
};

enum class Widget : uint8_t { kNone, kGripper, kTeleop, kSlider };

/// What the touch UI commands (the raw values InterfaceState carries).
struct UiState {
  bool gripper_closed = false;
  bool teleop_enabled = false;
  float slider = 0.0f;  // [0, 1]
};

/// Connection status shown on the screen.
enum class LinkStatus : uint8_t { kNoWifi, kConnecting, kConnected, kConfigured, kSynced };
const char* linkStatusText(LinkStatus status);

class UiStateMachine {
 public:
  explicit UiStateMachine(const UiLayout& layout = UiLayout(), const UiConfig& config = UiConfig());

  /// One touch sample: `touching` and, when touching, the point [px]. Returns true when the
  /// commanded state changed (redraw and publish).
  bool update(bool touching, int x, int y, uint32_t now_ms);

  /// Sets the commanded state (e.g. restored at boot, or set by a serial command); the slider is
  /// clamped to [0, 1].
  void setState(const UiState& state);

  /// Forces teleop off (e.g. the link dropped: the operator must switch it on again).
  bool disableTeleop();

  const UiState& state() const { return state_; }
  Widget captured() const { return captured_; }
  /// The slider position of factor 1:1 [0..1].
  float unityPosition() const { return unity_; }
  /// The factor shown for the current slider position [1].
  float factor() const { return scalingFactor(state_.slider, config_.scaling); }
  const UiLayout& layout() const { return layout_; }

 private:
  Widget hit(int x, int y) const;
  bool setSlider(int x);

  UiLayout layout_;
  UiConfig config_;
  UiState state_;
  float unity_;
  Widget captured_ = Widget::kNone;
  bool touching_ = false;
  int last_x_ = 0, last_y_ = 0;
  uint32_t press_ms_ = 0;
  uint32_t last_toggle_ms_[3] = {0, 0, 0};
  bool toggled_once_[3] = {false, false, false};
};

/// The filled height of a stiffness bar of `height` px for `counts` of a 12-bit FSR [px].
int barFill(uint16_t counts, int height, uint16_t full_scale = 4095);

}  // namespace teleimpedance
