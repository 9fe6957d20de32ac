// The USB serial setup console: WiFi and host settings stored on the device (no secrets in git).
//
//   wifi SSID PASSWORD     network to join (a password with spaces: everything after the SSID)
//   host ADDRESS [PORT]    m5_bridge address and TCP port (default 11411)
//   scaling MIN MAX [linear|geometric]   the host's slider map, for the factor shown on screen
//   show                   print the settings (password masked)
//   reboot                 restart with the saved settings
//   help
#pragma once

#include <cstddef>
#include <cstdint>

#include "teleimpedance/scaling.h"

namespace teleimpedance {

struct Settings {
  char ssid[33] = "";
  char password[65] = "";
  char host[65] = "";
  uint16_t port = 11411;
  ScalingRange scaling;
  bool complete() const { return ssid[0] != '\0' && host[0] != '\0' && port != 0; }
};

enum class ConsoleAction : uint8_t { kNone, kSaved, kShow, kReboot, kHelp, kError };

struct ConsoleReply {
  ConsoleAction action = ConsoleAction::kNone;
  char text[160] = "";
};

/// Handles one line; on kSaved `settings` was changed (the caller persists it).
ConsoleReply handleConsoleLine(const char* line, Settings& settings);

/// The settings as text, password masked (for "show" and the boot log).
void describeSettings(const Settings& settings, char* out, size_t capacity);

}  // namespace teleimpedance
