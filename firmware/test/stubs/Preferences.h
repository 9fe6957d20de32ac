// Host stand-in (see Arduino.h): Preferences (NVS) as in Arduino-ESP32 2.0.x.
#pragma once
#include "Arduino.h"

class Preferences {
 public:
  bool begin(const char* name, bool read_only = false, const char* partition = nullptr);
  void end();
  size_t getString(const char* key, char* value, size_t max_len);
  size_t putString(const char* key, const char* value);
  uint16_t getUShort(const char* key, uint16_t default_value = 0);
  size_t putUShort(const char* key, uint16_t value);
  float getFloat(const char* key, float default_value = 0.0f);
  size_t putFloat(const char* key, float value);
  uint8_t getUChar(const char* key, uint8_t default_value = 0);
  size_t putUChar(const char* key, uint8_t value);
};
