// Force-sensitive resistor reading: oversampling (a trimmed mean of a burst of ADC samples) and a
// first-order low-pass filter, on raw 12-bit counts (the calibration to stiffness is on the host).
//
// The FSRs sit on G35 and G36, ADC1 channels (GPIO36 = ADC1_CH0, GPIO35 = ADC1_CH7): ADC2 cannot
// be read while WiFi is on. Each FSR is the lower leg of a divider with a 3.3 kOhm resistor
// (paper, Section III-C), so the voltage rises with the pressure.
#pragma once

#include <cstddef>
#include <cstdint>

namespace teleimpedance {

struct FsrFilterConfig {
  uint8_t trim = 2;               // samples dropped at each end of a sorted burst [1]
  float cutoff_hz = 15.0f;        // low-pass cut-off [Hz]
  float sample_rate_hz = 200.0f;  // bursts per second (the UI/sensor task rate) [Hz]
  uint16_t max_count = 4095;      // full scale of the ADC [counts]
};

class FsrFilter {
 public:
  static constexpr size_t kMaxBurst = 32;

  explicit FsrFilter(const FsrFilterConfig& config = FsrFilterConfig());

  /// Adds one burst of `n` raw samples (n <= kMaxBurst; extra samples are ignored; samples above
  /// full scale are clamped) and returns the filtered value [counts]. The first burst initialises
  /// the filter (no ramp from zero). A burst of 0 samples changes nothing.
  uint16_t update(const uint16_t* samples, size_t n);

  /// The filtered value, rounded [counts].
  uint16_t value() const;
  /// The trimmed mean of the last burst [counts].
  float lastBurstMean() const { return last_mean_; }
  /// The low-pass coefficient per burst, 1 - exp(-2 pi fc / fs) [1].
  float alpha() const { return alpha_; }
  void reset();

 private:
  FsrFilterConfig config_;
  float alpha_;
  float state_ = 0.0f;
  float last_mean_ = 0.0f;
  bool initialised_ = false;
};

/// The trimmed mean of `n` samples: sorted, `trim` dropped at each end (fewer when n is small).
float trimmedMean(const uint16_t* samples, size_t n, uint8_t trim, uint16_t max_count);

}  // namespace teleimpedance
