#include "teleimpedance/ui.h"

namespace teleimpedance {

const char* linkStatusText(LinkStatus status) {
  switch (status) {
    case LinkStatus::kNoWifi: return "no WiFi";
    case LinkStatus::kConnecting: return "connecting";
    case LinkStatus::kConnected: return "connected, no topics";
    case LinkStatus::kConfigured: return "configured";
    case LinkStatus::kSynced: return "online";
  }
  return "?";
}

UiStateMachine::UiStateMachine(const UiLayout& layout, const UiConfig& config)
    : layout_(layout), config_(config), unity_(scalingPosition(1.0f, config.scaling)) {
  state_.slider = config.initial_slider >= 0.0f && config.initial_slider <= 1.0f
                      ? config.initial_slider
                      : unity_;
}

Widget UiStateMachine::hit(int x, int y) const {
  if (layout_.gripper.contains(x, y)) return Widget::kGripper;
  if (layout_.teleop.contains(x, y)) return Widget::kTeleop;
  if (layout_.slider.contains(x, y)) return Widget::kSlider;
  return Widget::kNone;
}

bool UiStateMachine::setSlider(int x) {
  float p = sliderPositionFromTouch(x, layout_.sliderX0(), layout_.sliderX1());
  p = applyDetent(p, unity_, config_.detent_width);
  if (p == state_.slider) return false;
  state_.slider = p;
  return true;
}

void UiStateMachine::setState(const UiState& state) {
  state_ = state;
  state_.slider = sliderPositionFromTouch(0, 0, 1);  // 0
  if (state.slider >= 0.0f) state_.slider = state.slider > 1.0f ? 1.0f : state.slider;
}

bool UiStateMachine::disableTeleop() {
  if (!state_.teleop_enabled) return false;
  state_.teleop_enabled = false;
  return true;
}

bool UiStateMachine::update(bool touching, int x, int y, uint32_t now_ms) {
  bool changed = false;
  if (touching && !touching_) {  // press
    touching_ = true;
    press_ms_ = now_ms;
    captured_ = hit(x, y);
    last_x_ = x;
    last_y_ = y;
    if (captured_ == Widget::kSlider) changed = setSlider(x);
    return changed;
  }
  if (touching) {  // held
    last_x_ = x;
    last_y_ = y;
    if (captured_ == Widget::kSlider) changed = setSlider(x);
    return changed;
  }
  if (!touching_) return false;
  // release: at the last point seen
  touching_ = false;
  const Widget w = captured_;
  captured_ = Widget::kNone;
  if (w != Widget::kGripper && w != Widget::kTeleop) return false;
  const Rect& r = w == Widget::kGripper ? layout_.gripper : layout_.teleop;
  if (!r.contains(last_x_, last_y_)) return false;
  if (static_cast<uint32_t>(now_ms - press_ms_) < config_.min_press_ms) return false;
  const int k = static_cast<int>(w);
  if (toggled_once_[k] && static_cast<uint32_t>(now_ms - last_toggle_ms_[k]) < config_.guard_ms)
    return false;
  toggled_once_[k] = true;
  last_toggle_ms_[k] = now_ms;
  if (w == Widget::kGripper) {
    state_.gripper_closed = !state_.gripper_closed;
  } else {
    state_.teleop_enabled = !state_.teleop_enabled;
  }
  return true;
}

int barFill(uint16_t counts, int height, uint16_t full_scale) {
  if (height <= 0 || full_scale == 0) return 0;
  if (counts > full_scale) counts = full_scale;
  return static_cast<int>((static_cast<uint32_t>(counts) * static_cast<uint32_t>(height) +
                           full_scale / 2) / full_scale);
}

}  // namespace teleimpedance
