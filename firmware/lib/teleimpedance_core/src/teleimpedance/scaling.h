// Motion scaling: the slider position p in [0, 1] (what InterfaceState.scaling carries, raw) and
// the factor it stands for, factor = robot displacement / hand displacement.
//
// The host maps p to the factor (teleop config scaling_min, scaling_max); the device only shows the
// factor, so its map must be the host's. Two maps:
// - kLinear (the teleop core's, the default): f(p) = f_min + (f_max - f_min) p, inverse
//   p(f) = (f - f_min) / (f_max - f_min); 1:1 at p1 = (1 - f_min) / (f_max - f_min) (0.444 with
//   the defaults 0.2..2.0).
// - kGeometric: f(p) = f_min (f_max / f_min)^p, inverse p(f) = ln(f / f_min) / ln(f_max / f_min):
//   equal slider moves multiply the factor by equal ratios (0.2, 0.632, 2.0 at p = 0, 0.5, 1);
//   1:1 at p1 = ln(1 / f_min) / ln(f_max / f_min) (0.699).
// p is clamped to [0, 1] (NaN -> 0, the slowest); f_min == f_max gives a constant factor.
#pragma once

#include <cstdint>

namespace teleimpedance {

enum class ScalingMap : uint8_t { kLinear, kGeometric };

struct ScalingRange {
  float min = 0.2f;  // factor at p = 0 [1]
  float max = 2.0f;  // factor at p = 1 [1]
  ScalingMap map = ScalingMap::kLinear;
};

/// The factor for slider position `p` (clamped to [0, 1]; NaN counts as 0, the slowest).
float scalingFactor(float p, const ScalingRange& range = ScalingRange());
/// The slider position of factor `f` (clamped to the range).
float scalingPosition(float f, const ScalingRange& range = ScalingRange());

/// The slider position under a finger at screen column `x` [px]: the knob's centre travels from
/// `x0` (p = 0) to `x1` (p = 1), so p = (x - x0) / (x1 - x0), clamped.
float sliderPositionFromTouch(int x, int x0, int x1);
/// The knob centre's column for position `p` [px], the inverse of sliderPositionFromTouch.
int sliderKnobX(float p, int x0, int x1);
/// Snaps `p` to `detent` when within `width` of it (so that 1:1 is easy to hit).
float applyDetent(float p, float detent, float width);

}  // namespace teleimpedance
