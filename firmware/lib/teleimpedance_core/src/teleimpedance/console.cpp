#include "teleimpedance/console.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace teleimpedance {

namespace {

const char* skipSpaces(const char* p) {
  while (*p == ' ' || *p == '\t') ++p;
  return p;
}

/// Copies the next word into `out` (truncation is an error); returns the rest, or nullptr.
const char* word(const char* p, char* out, size_t capacity) {
  p = skipSpaces(p);
  size_t n = 0;
  while (p[n] && p[n] != ' ' && p[n] != '\t' && p[n] != '\r' && p[n] != '\n') ++n;
  if (n == 0 || n >= capacity) return nullptr;
  std::memcpy(out, p, n);
  out[n] = '\0';
  return p + n;
}

void rest(const char* p, char* out, size_t capacity) {
  p = skipSpaces(p);
  size_t n = std::strlen(p);
  while (n > 0 && (p[n - 1] == '\r' || p[n - 1] == '\n' || p[n - 1] == ' ')) --n;
  if (n >= capacity) n = capacity - 1;
  std::memcpy(out, p, n);
  out[n] = '\0';
}

ConsoleReply reply(ConsoleAction action, const char* text) {
  ConsoleReply r;
  r.action = action;
  std::snprintf(r.text, sizeof(r.text), "%s", text);
  return r;
}

}  // namespace

void describeSettings(const Settings& s, char* out, size_t capacity) {
  std::snprintf(out, capacity, "wifi=\"%s\" password=%s host=%s port=%u scaling=%.3g..%.3g %s",
                s.ssid, s.password[0] ? "****" : "(none)", s.host[0] ? s.host : "(unset)",
                static_cast<unsigned>(s.port), static_cast<double>(s.scaling.min),
                static_cast<double>(s.scaling.max),
                s.scaling.map == ScalingMap::kGeometric ? "geometric" : "linear");
}

ConsoleReply handleConsoleLine(const char* line, Settings& settings) {
  char cmd[16];
  const char* p = word(line, cmd, sizeof(cmd));
  if (!p) return reply(ConsoleAction::kNone, "");
  if (std::strcmp(cmd, "help") == 0)
    return reply(ConsoleAction::kHelp,
                 "commands: wifi SSID PASSWORD | host ADDRESS [PORT] | scaling MIN MAX "
                 "[linear|geometric] | show | reboot");
  if (std::strcmp(cmd, "show") == 0) {
    ConsoleReply r;
    r.action = ConsoleAction::kShow;
    describeSettings(settings, r.text, sizeof(r.text));
    return r;
  }
  if (std::strcmp(cmd, "reboot") == 0) return reply(ConsoleAction::kReboot, "rebooting");
  if (std::strcmp(cmd, "wifi") == 0) {
    Settings next = settings;
    p = word(p, next.ssid, sizeof(next.ssid));
    if (!p) return reply(ConsoleAction::kError, "error: usage: wifi SSID PASSWORD (SSID <= 32 chars)");
    char password[sizeof(next.password) + 1];
    rest(p, password, sizeof(password));
    if (std::strlen(password) >= sizeof(next.password))
      return reply(ConsoleAction::kError, "error: password longer than 64 characters");
    std::memcpy(next.password, password, std::strlen(password) + 1);
    settings = next;
    return reply(ConsoleAction::kSaved, "saved wifi; reboot to apply");
  }
  if (std::strcmp(cmd, "host") == 0) {
    Settings next = settings;
    p = word(p, next.host, sizeof(next.host));
    if (!p) return reply(ConsoleAction::kError, "error: usage: host ADDRESS [PORT]");
    char port_text[8];
    const char* q = word(p, port_text, sizeof(port_text));
    if (q) {
      char* end = nullptr;
      const long port = std::strtol(port_text, &end, 10);
      if (*end != '\0' || port < 1 || port > 65535)
        return reply(ConsoleAction::kError, "error: port must be 1..65535");
      next.port = static_cast<uint16_t>(port);
    } else {
      next.port = 11411;
    }
    settings = next;
    return reply(ConsoleAction::kSaved, "saved host; reboot to apply");
  }
  if (std::strcmp(cmd, "scaling") == 0) {
    char a[16], b[16], m[16] = "linear";
    const char* q = word(p, a, sizeof(a));
    q = q ? word(q, b, sizeof(b)) : nullptr;
    if (!q) return reply(ConsoleAction::kError, "error: usage: scaling MIN MAX [linear|geometric]");
    word(q, m, sizeof(m));
    char* end_a = nullptr;
    char* end_b = nullptr;
    const float lo = std::strtof(a, &end_a);
    const float hi = std::strtof(b, &end_b);
    if (*end_a || *end_b || !(lo > 0.0f) || !(hi >= lo))
      return reply(ConsoleAction::kError, "error: need 0 < MIN <= MAX");
    ScalingMap map;
    if (std::strcmp(m, "linear") == 0) map = ScalingMap::kLinear;
    else if (std::strcmp(m, "geometric") == 0) map = ScalingMap::kGeometric;
    else return reply(ConsoleAction::kError, "error: map must be linear or geometric");
    settings.scaling = ScalingRange{lo, hi, map};
    return reply(ConsoleAction::kSaved, "saved scaling");
  }
  return reply(ConsoleAction::kError, "error: unknown command (help)");
}

}  // namespace teleimpedance
