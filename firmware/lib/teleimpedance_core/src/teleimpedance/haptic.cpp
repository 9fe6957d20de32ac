#include "teleimpedance/haptic.h"

#include <cmath>

namespace teleimpedance {

float sanitizeIntensity(float intensity) {
  if (!std::isfinite(intensity) || intensity < 0.0f) return 0.0f;
  return intensity > 1.0f ? 1.0f : intensity;
}

void HapticController::command(float intensity, uint32_t now_ms) {
  intensity_ = sanitizeIntensity(intensity);
  received_ms_ = now_ms;
  active_ = true;
}

float HapticController::intensity(uint32_t now_ms) const {
  if (!active_ || static_cast<uint32_t>(now_ms - received_ms_) > config_.timeout_ms) return 0.0f;
  return intensity_;
}

uint8_t HapticController::level(uint32_t now_ms) const {
  const float i = intensity(now_ms);
  if (i < config_.deadband || i <= 0.0f) return 0;
  const float span = 1.0f - config_.deadband;
  const float u = span > 0.0f ? (i - config_.deadband) / span : 1.0f;
  const float level = config_.min_level + (config_.max_level - config_.min_level) * u;
  return static_cast<uint8_t>(std::lround(level < 0.0f ? 0.0f : (level > 255.0f ? 255.0f : level)));
}

}  // namespace teleimpedance
