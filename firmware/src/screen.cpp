#include "screen.h"

#include <M5Unified.h>

#include <cstdio>

using teleimpedance::barFill;
using teleimpedance::HandleUi;
using teleimpedance::Rect;

namespace {
constexpr uint16_t kBackground = TFT_BLACK;
constexpr uint16_t kTrack = 0x4208;  // dark grey
}  // namespace

void Screen::begin(const char* setup_hint) {
  M5.Display.setRotation(1);
  M5.Display.fillScreen(kBackground);
  M5.Display.setTextDatum(top_left);
  if (setup_hint) {
    M5.Display.setTextColor(TFT_YELLOW, kBackground);
    M5.Display.drawString(setup_hint, 4, 200);
  }
}

void Screen::drawStatus(const HandleUi& ui, float battery_v) {
  const Rect& r = ui.ui().layout().status;
  const int status = static_cast<int>(ui.link());
  const int battery_dv = static_cast<int>(battery_v * 10.0f + 0.5f);
  if (status == last_status_ && battery_dv == last_battery_dv_) return;
  last_status_ = status;
  last_battery_dv_ = battery_dv;
  M5.Display.fillRect(r.x, r.y, r.w, r.h, kBackground);
  const uint16_t color = ui.link() == teleimpedance::LinkStatus::kSynced ? TFT_GREEN : TFT_ORANGE;
  M5.Display.fillCircle(r.x + 10, r.y + r.h / 2, 6, color);
  M5.Display.setTextColor(TFT_WHITE, kBackground);
  M5.Display.drawString(teleimpedance::linkStatusText(ui.link()), r.x + 22, r.y + 4);
  char text[16];
  std::snprintf(text, sizeof(text), "%.1f V", static_cast<double>(battery_v));
  M5.Display.drawString(text, r.x + r.w - 60, r.y + 4);
}

void Screen::drawBar(const Rect& r, uint16_t counts, const char* label, uint16_t color) {
  const int fill = barFill(counts, r.h);
  M5.Display.fillRect(r.x, r.y, r.w, r.h - fill, kTrack);
  M5.Display.fillRect(r.x, r.y + r.h - fill, r.w, fill, color);
  M5.Display.setTextColor(TFT_WHITE, kBackground);
  M5.Display.drawString(label, r.x + 4, r.y + r.h + 2);
}

void Screen::drawSlider(const HandleUi& ui) {
  const auto& l = ui.ui().layout();
  const int knob = teleimpedance::sliderKnobX(ui.ui().state().slider, l.sliderX0(), l.sliderX1());
  if (knob == last_knob_) return;
  last_knob_ = knob;
  const Rect& r = l.slider;
  M5.Display.fillRect(r.x, r.y, r.w, r.h, kBackground);
  const int cy = r.y + r.h / 2 + 6;
  M5.Display.fillRoundRect(l.sliderX0(), cy - 3, l.sliderX1() - l.sliderX0(), 6, 3, kTrack);
  const int unity = teleimpedance::sliderKnobX(ui.ui().unityPosition(), l.sliderX0(), l.sliderX1());
  M5.Display.drawFastVLine(unity, cy - 8, 16, TFT_LIGHTGREY);  // the 1:1 detent
  M5.Display.fillCircle(knob, cy, l.knob_radius - 2, TFT_CYAN);
  char text[24];
  std::snprintf(text, sizeof(text), "scale x%.2f", static_cast<double>(ui.ui().factor()));
  M5.Display.setTextColor(TFT_WHITE, kBackground);
  M5.Display.drawString(text, r.x + 4, r.y);
}

void Screen::drawButton(const Rect& r, const char* title, const char* value, bool on) {
  M5.Display.fillRoundRect(r.x, r.y, r.w, r.h, 8, on ? TFT_DARKGREEN : kTrack);
  M5.Display.setTextColor(TFT_WHITE, on ? TFT_DARKGREEN : kTrack);
  M5.Display.drawString(title, r.x + 10, r.y + 10);
  M5.Display.drawString(value, r.x + 10, r.y + 40);
}

void Screen::draw(const HandleUi& ui, float battery_v, uint32_t /*now_ms*/, bool force) {
  if (force) {
    last_fill_t_ = last_fill_r_ = last_knob_ = last_status_ = last_battery_dv_ = -1;
    last_gripper_ = last_teleop_ = -1;
  }
  const auto& l = ui.ui().layout();
  drawStatus(ui, battery_v);
  const int fill_t = barFill(ui.fsrTranslational(), l.bar_translational.h);
  const int fill_r = barFill(ui.fsrRotational(), l.bar_rotational.h);
  if (fill_t != last_fill_t_) drawBar(l.bar_translational, ui.fsrTranslational(), "K t", TFT_BLUE);
  if (fill_r != last_fill_r_) drawBar(l.bar_rotational, ui.fsrRotational(), "K r", TFT_MAGENTA);
  last_fill_t_ = fill_t;
  last_fill_r_ = fill_r;
  drawSlider(ui);
  const auto& s = ui.ui().state();
  if (static_cast<int>(s.gripper_closed) != last_gripper_) {
    drawButton(l.gripper, "GRIPPER", s.gripper_closed ? "closed" : "open", s.gripper_closed);
    last_gripper_ = s.gripper_closed;
  }
  if (static_cast<int>(s.teleop_enabled) != last_teleop_) {
    drawButton(l.teleop, "TELEOP", s.teleop_enabled ? "ON" : "off", s.teleop_enabled);
    last_teleop_ = s.teleop_enabled;
  }
}
