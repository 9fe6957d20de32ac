#include "app.h"

#include <M5Unified.h>
#include <WiFi.h>

#include "screen.h"
#include "settings_store.h"
#include "teleimpedance/console.h"
#include "teleimpedance/device.h"
#include "teleimpedance/handle_ui.h"
#include "wifi_tcp_hardware.h"

namespace app {
namespace {

using namespace teleimpedance;

// FSR inputs: ADC1 pins, usable while WiFi is on (ADC2 is not).
constexpr int kPinFsrTranslational = 36;  // G36, ADC1_CH0
constexpr int kPinFsrRotational = 35;     // G35, ADC1_CH7
constexpr size_t kBurst = 16;             // oversampling: ADC samples per tick and FSR
constexpr uint32_t kUiPeriodMs = 5;       // UI/sensor task rate 200 Hz
constexpr uint32_t kDrawPeriodMs = 50;    // display refresh 20 Hz

Settings g_settings;
SharedState g_shared;
WifiTcpHardware* g_hardware = nullptr;
InterfaceDevice* g_device = nullptr;
HandleUi* g_ui = nullptr;
Screen g_screen;
char g_line[160];
size_t g_line_len = 0;
uint32_t g_last_draw_ms = 0;
uint32_t g_last_battery_ms = 0;
float g_battery_v = 0.0f;
int g_vibration = -1;  // last level written to the PMIC (an I2C write: only on change)

// The ROS task: the only code that touches the node handle (InterfaceDevice) and the socket.
void rosTask(void*) {
  for (;;) {
    g_device->step();
    vTaskDelay(1);  // 1 ms tick: InterfaceState every 10 ms, input drained every tick
  }
}

void consoleTick() {
  while (Serial.available() > 0) {
    const int c = Serial.read();
    if (c < 0) break;
    if (c != '\n' && c != '\r') {
      if (g_line_len + 1 < sizeof(g_line)) g_line[g_line_len++] = static_cast<char>(c);
      continue;
    }
    g_line[g_line_len] = '\0';
    g_line_len = 0;
    const ConsoleReply reply = handleConsoleLine(g_line, g_settings);
    if (reply.action == ConsoleAction::kSaved) settings_store::save(g_settings);
    if (reply.text[0]) Serial.println(reply.text);
    if (reply.action == ConsoleAction::kReboot) {
      Serial.flush();
      ESP.restart();
    }
  }
}

}  // namespace

void setup() {
  auto cfg = M5.config();
  cfg.serial_baudrate = 115200;
  M5.begin(cfg);  // detects the Core2's AXP192 or AXP2101: setVibration works on both
  M5.Power.setVibration(0);

  settings_store::load(g_settings);
  char text[160];
  describeSettings(g_settings, text, sizeof(text));
  Serial.printf("teleimpedance handle: %s\n", text);
  Serial.println("setup over this console: help | wifi SSID PASSWORD | host ADDRESS [PORT] | reboot");

  analogReadResolution(12);
  analogSetPinAttenuation(kPinFsrTranslational, ADC_11db);  // 0..~3.1 V full scale
  analogSetPinAttenuation(kPinFsrRotational, ADC_11db);

  UiConfig ui_config;
  ui_config.scaling = g_settings.scaling;
  FsrFilterConfig fsr_config;
  fsr_config.sample_rate_hz = 1000.0f / kUiPeriodMs;
  g_ui = new HandleUi(g_shared, UiLayout(), ui_config, fsr_config, HapticConfig());
  g_screen.begin(g_settings.complete() ? nullptr : "setup: USB serial 115200, type help");

  if (g_settings.ssid[0]) {
    WiFi.mode(WIFI_STA);
    WiFi.setSleep(false);         // no modem sleep: it adds up to ~100 ms of latency
    WiFi.setAutoReconnect(true);  // rejoin the access point after a drop
    WiFi.begin(g_settings.ssid, g_settings.password);
  }
  if (g_settings.complete()) {
    g_hardware = new WifiTcpHardware(g_settings.host, g_settings.port);
    g_device = new InterfaceDevice(*g_hardware, g_shared);
    // Core 0 (with the WiFi stack), above the Arduino loop's priority.
    xTaskCreatePinnedToCore(rosTask, "ros", 8192, nullptr, 3, nullptr, 0);
  }
}

void loop() {
  const uint32_t start = millis();
  M5.update();
  consoleTick();

  UiReadings r;
  r.now_ms = start;
  if (M5.Touch.getCount() > 0) {
    const auto& t = M5.Touch.getDetail(0);
    r.touching = t.isPressed();
    r.x = t.x;
    r.y = t.y;
  }
  uint16_t fsr_t[kBurst], fsr_r[kBurst];
  for (size_t i = 0; i < kBurst; ++i) {  // interleaved, so both see the same noise window
    fsr_t[i] = static_cast<uint16_t>(analogRead(kPinFsrTranslational));
    fsr_r[i] = static_cast<uint16_t>(analogRead(kPinFsrRotational));
  }
  r.fsr_translational = fsr_t;
  r.n_translational = kBurst;
  r.fsr_rotational = fsr_r;
  r.n_rotational = kBurst;
  if (start - g_last_battery_ms > 1000 || g_last_battery_ms == 0) {
    g_last_battery_ms = start;
    const int mv = M5.Power.getBatteryVoltage();
    g_battery_v = mv > 0 ? mv / 1000.0f : 0.0f;
  }
  r.battery = g_battery_v;
  r.wifi_up = WiFi.status() == WL_CONNECTED;

  const UiActions a = g_ui->tick(r);
  if (a.vibration != g_vibration) {
    g_vibration = a.vibration;
    M5.Power.setVibration(a.vibration);
  }
  if (a.redraw || start - g_last_draw_ms >= kDrawPeriodMs) {
    g_last_draw_ms = start;
    g_screen.draw(*g_ui, g_battery_v, start, false);
  }
  const uint32_t spent = millis() - start;
  delay(spent < kUiPeriodMs ? kUiPeriodMs - spent : 1);
}

}  // namespace app
