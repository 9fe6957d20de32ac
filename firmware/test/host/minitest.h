// A minimal test runner for the host-compiled core (no framework download needed).
// Prints one line per failed check, then "N passed, M failed"; exit code 1 on any failure.
#pragma once

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace minitest {

struct Case {
  const char* name;
  void (*fn)();
};

inline std::vector<Case>& registry() {
  static std::vector<Case> cases;
  return cases;
}
inline int& failures() {
  static int n = 0;
  return n;
}
struct Registrar {
  Registrar(const char* name, void (*fn)()) { registry().push_back({name, fn}); }
};
inline void fail(const char* file, int line, const std::string& what) {
  ++failures();
  std::printf("  %s:%d: check failed: %s\n", file, line, what.c_str());
}

inline int run(const char* filter) {
  int passed = 0, failed = 0;
  for (const Case& c : registry()) {
    if (filter && std::string(c.name).find(filter) == std::string::npos) continue;
    const int before = failures();
    c.fn();
    if (failures() == before) {
      ++passed;
      std::printf("ok %s\n", c.name);
    } else {
      ++failed;
      std::printf("FAIL %s\n", c.name);
    }
  }
  std::printf("%d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}

}  // namespace minitest

#define TEST(name)                                                    \
  static void name();                                                 \
  static const minitest::Registrar registrar_##name(#name, &name);    \
  static void name()

#define CHECK(cond)                                           \
  do {                                                        \
    if (!(cond)) minitest::fail(__FILE__, __LINE__, #cond);   \
  } while (0)

#define CHECK_EQ(a, b)                                                                         \
  do {                                                                                         \
    const auto va_ = (a);                                                                      \
    const auto vb_ = (b);                                                                      \
    if (!(va_ == vb_))                                                                         \
      minitest::fail(__FILE__, __LINE__,                                                       \
                     std::string(#a " == " #b " (") + std::to_string(va_) + " vs " +           \
                         std::to_string(vb_) + ")");                                           \
  } while (0)

#define CHECK_NEAR(a, b, tol)                                                                  \
  do {                                                                                         \
    const double va_ = (a);                                                                    \
    const double vb_ = (b);                                                                    \
    if (!(std::fabs(va_ - vb_) <= (tol)))                                                      \
      minitest::fail(__FILE__, __LINE__,                                                       \
                     std::string(#a " ~ " #b " (") + std::to_string(va_) + " vs " +            \
                         std::to_string(vb_) + ")");                                           \
  } while (0)
