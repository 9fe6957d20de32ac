// Draws the HandleUi state on the Core2's 320 x 240 display (M5Unified / M5GFX).
#pragma once

#include <cstdint>

#include "teleimpedance/handle_ui.h"

class Screen {
 public:
  void begin(const char* setup_hint);
  /// Redraws what changed; `force` redraws everything.
  void draw(const teleimpedance::HandleUi& ui, float battery_v, uint32_t now_ms, bool force);

 private:
  void drawStatus(const teleimpedance::HandleUi& ui, float battery_v);
  void drawBar(const teleimpedance::Rect& r, uint16_t counts, const char* label, uint16_t color);
  void drawSlider(const teleimpedance::HandleUi& ui);
  void drawButton(const teleimpedance::Rect& r, const char* title, const char* value, bool on);

  int last_fill_t_ = -1, last_fill_r_ = -1;
  int last_knob_ = -1;
  int last_status_ = -1;
  int last_battery_dv_ = -1;
  int last_gripper_ = -1, last_teleop_ = -1;
};
