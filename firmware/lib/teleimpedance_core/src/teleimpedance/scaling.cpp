#include "teleimpedance/scaling.h"

#include <cmath>

namespace teleimpedance {

namespace {
float clamp01(float p) {
  if (!(p >= 0.0f)) return 0.0f;  // also NaN
  return p > 1.0f ? 1.0f : p;
}
}  // namespace

float scalingFactor(float p, const ScalingRange& range) {
  p = clamp01(p);
  if (!(range.min > 0.0f) || !(range.max > range.min)) return range.min > 0.0f ? range.min : 1.0f;
  if (range.map == ScalingMap::kGeometric) return range.min * std::pow(range.max / range.min, p);
  return range.min + (range.max - range.min) * p;
}

float scalingPosition(float f, const ScalingRange& range) {
  if (!(range.min > 0.0f) || !(range.max > range.min)) return 0.0f;
  if (!(f > range.min)) return 0.0f;
  if (f >= range.max) return 1.0f;
  if (range.map == ScalingMap::kGeometric)
    return clamp01(std::log(f / range.min) / std::log(range.max / range.min));
  return clamp01((f - range.min) / (range.max - range.min));
}

float sliderPositionFromTouch(int x, int x0, int x1) {
  if (x1 <= x0) return 0.0f;
  return clamp01(static_cast<float>(x - x0) / static_cast<float>(x1 - x0));
}

int sliderKnobX(float p, int x0, int x1) {
  return x0 + static_cast<int>(std::lround(clamp01(p) * static_cast<float>(x1 - x0)));
}

float applyDetent(float p, float detent, float width) {
  return std::fabs(p - detent) <= width ? detent : p;
}

}  // namespace teleimpedance
