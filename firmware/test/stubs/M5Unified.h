// Host stand-in (see Arduino.h): the parts of M5Unified 0.2.x / M5GFX the app uses.
#pragma once
#include "Arduino.h"

enum textdatum_t : uint8_t { top_left = 0, middle_center = 4 };
constexpr uint16_t TFT_BLACK = 0x0000, TFT_WHITE = 0xFFFF, TFT_GREEN = 0x07E0, TFT_ORANGE = 0xFDA0,
                   TFT_YELLOW = 0xFFE0, TFT_BLUE = 0x001F, TFT_MAGENTA = 0xF81F, TFT_CYAN = 0x07FF,
                   TFT_LIGHTGREY = 0xD69A, TFT_DARKGREEN = 0x03E0;

namespace m5 {
struct touch_detail_t {
  int16_t x = 0, y = 0;
  bool isPressed() const;
};
class Touch_Class {
 public:
  uint8_t getCount() const;
  const touch_detail_t& getDetail(size_t index = 0) const;
};
class Power_Class {
 public:
  void setVibration(uint8_t level);
  int16_t getBatteryVoltage();
};
class M5GFX {
 public:
  void setRotation(uint_fast8_t r);
  void fillScreen(uint32_t color);
  void setTextDatum(textdatum_t datum);
  void setTextColor(uint32_t fg, uint32_t bg);
  size_t drawString(const char* text, int32_t x, int32_t y);
  void fillRect(int32_t x, int32_t y, int32_t w, int32_t h, uint32_t color);
  void fillCircle(int32_t x, int32_t y, int32_t r, uint32_t color);
  void fillRoundRect(int32_t x, int32_t y, int32_t w, int32_t h, int32_t r, uint32_t color);
  void drawFastVLine(int32_t x, int32_t y, int32_t h, uint32_t color);
};
class M5Unified {
 public:
  struct config_t {
    uint32_t serial_baudrate = 115200;
  };
  config_t config() const;
  void begin(const config_t& cfg);
  void update();
  Power_Class Power;
  Touch_Class Touch;
  M5GFX Display;
};
}  // namespace m5
extern m5::M5Unified M5;
