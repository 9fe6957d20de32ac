#include "teleimpedance/fsr_filter.h"

#include <cmath>

namespace teleimpedance {

float trimmedMean(const uint16_t* samples, size_t n, uint8_t trim, uint16_t max_count) {
  if (n == 0) return 0.0f;
  if (n > FsrFilter::kMaxBurst) n = FsrFilter::kMaxBurst;
  uint16_t sorted[FsrFilter::kMaxBurst];
  for (size_t i = 0; i < n; ++i) {
    const uint16_t v = samples[i] > max_count ? max_count : samples[i];
    size_t j = i;
    while (j > 0 && sorted[j - 1] > v) {  // insertion sort: n <= 32
      sorted[j] = sorted[j - 1];
      --j;
    }
    sorted[j] = v;
  }
  size_t drop = trim;
  while (drop > 0 && n <= 2 * drop) --drop;  // keep at least one sample
  uint32_t sum = 0;
  for (size_t i = drop; i < n - drop; ++i) sum += sorted[i];
  return static_cast<float>(sum) / static_cast<float>(n - 2 * drop);
}

FsrFilter::FsrFilter(const FsrFilterConfig& config) : config_(config) {
  const float fs = config.sample_rate_hz > 0.0f ? config.sample_rate_hz : 1.0f;
  const float fc = config.cutoff_hz > 0.0f ? config.cutoff_hz : fs;
  alpha_ = 1.0f - std::exp(-2.0f * 3.14159265358979f * fc / fs);
}

uint16_t FsrFilter::update(const uint16_t* samples, size_t n) {
  if (n == 0) return value();
  last_mean_ = trimmedMean(samples, n, config_.trim, config_.max_count);
  if (!initialised_) {
    state_ = last_mean_;
    initialised_ = true;
  } else {
    state_ += alpha_ * (last_mean_ - state_);
  }
  return value();
}

uint16_t FsrFilter::value() const {
  float v = state_ + 0.5f;
  if (v < 0.0f) v = 0.0f;
  if (v > config_.max_count) v = config_.max_count;
  return static_cast<uint16_t>(v);
}

void FsrFilter::reset() {
  state_ = 0.0f;
  last_mean_ = 0.0f;
  initialised_ = false;
}

}  // namespace teleimpedance
