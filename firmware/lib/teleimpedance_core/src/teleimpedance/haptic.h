// Vibration from the haptic intensity (interface/haptic, std_msgs/Float32, 0..1), with auto-off.
//
// intensity i: NaN/inf -> 0, clamped to [0, 1]. Motor drive level (M5Unified setVibration, 0..255):
// 0 when i < deadband, else min_level + (max_level - min_level) * (i - deadband) / (1 - deadband),
// since the Core2's motor does not start below a minimum voltage. The motor stops by itself
// timeout_ms after the last intensity received (a dead link or a silent host never leaves it
// buzzing) and at once when the connection drops (stop()).
#pragma once

#include <cstdint>

namespace teleimpedance {

struct HapticConfig {
  uint32_t timeout_ms = 500;  // auto-off after the last received intensity [ms]
  float deadband = 0.02f;     // intensities below this are off [1]
  uint8_t min_level = 80;     // drive level at the deadband [0..255]
  uint8_t max_level = 255;    // drive level at intensity 1 [0..255]
};

class HapticController {
 public:
  explicit HapticController(const HapticConfig& config = HapticConfig()) : config_(config) {}

  /// A new intensity received at `now_ms`.
  void command(float intensity, uint32_t now_ms);
  /// Off until the next command.
  void stop() { active_ = false; }
  /// The intensity in force at `now_ms` [0..1] (0 after the timeout).
  float intensity(uint32_t now_ms) const;
  /// The motor drive level at `now_ms` [0..255].
  uint8_t level(uint32_t now_ms) const;

 private:
  HapticConfig config_;
  float intensity_ = 0.0f;
  uint32_t received_ms_ = 0;
  bool active_ = false;
};

/// NaN/inf -> 0, then clamped to [0, 1].
float sanitizeIntensity(float intensity);

}  // namespace teleimpedance
