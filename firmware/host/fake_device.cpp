// The firmware core running on a PC as a fake M5Stack Core2, over TCP to an m5_bridge.
//
//   fake_device (--host 127.0.0.1 --port 11411 | --fd FD) [--fsr-t N] [--fsr-r N] [--scaling P]
//               [--teleop 0|1] [--gripper 0|1] [--battery V] [--duration S] [--period-ms MS]
//
// --fd runs over an inherited file descriptor (a pty or serial line: m5_bridge's serial transport)
// instead of TCP. Like the firmware, one thread (main) owns the device and its session; an "UI" thread reads
// commands from stdin and writes the inputs into the shared snapshot:
//   fsr_t N | fsr_r N | scaling P | teleop 0|1 | gripper 0|1 | battery V
//   touch X Y | release       (drive the touch UI state machine at screen coordinates)
//   stats | quit
// stdout, one event per line (flushed): "connected", "disconnected", "configured",
// "unconfigured tx_stop|sync_timeout",
// "time SEC NSEC rtt_ms=N", "haptic VALUE level=L", "ui gripper=G teleop=T slider=P",
// "stats published=N connects=N disconnects=N time_syncs=N bad_payloads=N frames_in=N".
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include <memory>

#include "posix_fd_hardware.h"
#include "posix_tcp_hardware.h"
#include "teleimpedance/device.h"
#include "teleimpedance/haptic.h"
#include "teleimpedance/ui.h"

using namespace teleimpedance;

namespace {

std::atomic<bool> g_stop{false};
std::atomic<bool> g_stats{false};
std::mutex g_out;

void say(const std::string& line) {
  std::lock_guard<std::mutex> lock(g_out);
  std::fputs(line.c_str(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}

class Printer : public DeviceListener {
 public:
  HapticController haptic;
  Hardware* hw = nullptr;
  void onConnection(bool up) override {
    if (!up) haptic.stop();
    say(up ? "connected" : "disconnected");
  }
  void onConfigured() override { say("configured"); }
  void onUnconfigured(const char* reason) override { say(std::string("unconfigured ") + reason); }
  void onTimeSync(const rosmsg::Time& t, uint32_t rtt) override {
    say("time " + std::to_string(t.sec) + " " + std::to_string(t.nsec) + " rtt_ms=" +
        std::to_string(rtt));
  }
  void onHaptic(float value, uint32_t now_ms) override {
    haptic.command(value, now_ms);
    char buf[96];
    std::snprintf(buf, sizeof(buf), "haptic %.6g level=%u", static_cast<double>(value),
                  static_cast<unsigned>(haptic.level(now_ms)));
    say(buf);
  }
};

void onSignal(int) { g_stop = true; }

bool parseBool(const std::string& s) { return s == "1" || s == "true" || s == "on"; }

void uiThread(SharedState* shared, InterfaceInputs initial) {
  InterfaceInputs in = initial;
  UiConfig ui_config;
  ui_config.initial_slider = in.scaling;
  UiStateMachine ui(UiLayout(), ui_config);
  auto sync_ui = [&]() { ui.setState(UiState{in.gripper_closed, in.teleop_enabled, in.scaling}); };
  sync_ui();
  const auto t0 = std::chrono::steady_clock::now();
  auto ms = [&]() {
    return static_cast<uint32_t>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                     std::chrono::steady_clock::now() - t0)
                                     .count());
  };
  std::string line;
  int last_x = 0, last_y = 0;
  while (!g_stop && std::getline(std::cin, line)) {
    std::istringstream ss(line);
    std::string cmd;
    ss >> cmd;
    bool ui_event = false;
    if (cmd == "fsr_t") {
      ss >> in.fsr_translational;
    } else if (cmd == "fsr_r") {
      ss >> in.fsr_rotational;
    } else if (cmd == "scaling") {
      ss >> in.scaling;
    } else if (cmd == "teleop") {
      std::string v;
      ss >> v;
      in.teleop_enabled = parseBool(v);
    } else if (cmd == "gripper") {
      std::string v;
      ss >> v;
      in.gripper_closed = parseBool(v);
    } else if (cmd == "battery") {
      ss >> in.battery;
    } else if (cmd == "touch") {
      ss >> last_x >> last_y;
      ui.update(true, last_x, last_y, ms());
      ui_event = true;
    } else if (cmd == "release") {
      ui.update(false, last_x, last_y, ms());
      ui_event = true;
    } else if (cmd == "stats") {
      g_stats = true;
    } else if (cmd == "quit") {
      g_stop = true;
    } else if (!cmd.empty()) {
      say("error unknown command: " + cmd);
    }
    if (!ui_event) sync_ui();  // a direct command changed the state the UI toggles from
    if (ui_event) {
      in.gripper_closed = ui.state().gripper_closed;
      in.teleop_enabled = ui.state().teleop_enabled;
      in.scaling = ui.state().slider;
      char buf[96];
      std::snprintf(buf, sizeof(buf), "ui gripper=%d teleop=%d slider=%.4f",
                    in.gripper_closed ? 1 : 0, in.teleop_enabled ? 1 : 0,
                    static_cast<double>(in.scaling));
      say(buf);
    }
    shared->setInputs(in);
  }
  // stdin closed: keep running with the last inputs (the main thread decides when to stop)
}

void usage() {
  std::fprintf(stderr,
               "usage: fake_device (--host H --port P | --fd FD) [--fsr-t N] [--fsr-r N] [--scaling P] "
               "[--teleop 0|1] [--gripper 0|1] [--battery V] [--duration S] [--period-ms MS]\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::string host = "127.0.0.1";
  int port = 11411;
  int fd = -1;
  double duration = 0.0;
  InterfaceInputs in;
  in.scaling = 0.5f;
  DeviceConfig config;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) {
      usage();
      return 2;
    }
    const std::string v = argv[++i];
    if (a == "--host") host = v;
    else if (a == "--port") port = std::atoi(v.c_str());
    else if (a == "--fd") fd = std::atoi(v.c_str());
    else if (a == "--fsr-t") in.fsr_translational = static_cast<uint16_t>(std::atoi(v.c_str()));
    else if (a == "--fsr-r") in.fsr_rotational = static_cast<uint16_t>(std::atoi(v.c_str()));
    else if (a == "--scaling") in.scaling = std::strtof(v.c_str(), nullptr);
    else if (a == "--teleop") in.teleop_enabled = parseBool(v);
    else if (a == "--gripper") in.gripper_closed = parseBool(v);
    else if (a == "--battery") in.battery = std::strtof(v.c_str(), nullptr);
    else if (a == "--duration") duration = std::atof(v.c_str());
    else if (a == "--period-ms") config.publish_period_ms = static_cast<uint32_t>(std::atoi(v.c_str()));
    else {
      usage();
      return 2;
    }
  }
  if (port <= 0 || port > 65535 || config.publish_period_ms == 0) {
    usage();
    return 2;
  }
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);

  std::unique_ptr<Hardware> hw;
  if (fd >= 0) {
    hw.reset(new PosixFdHardware(fd));
  } else {
    hw.reset(new PosixTcpHardware(host, port));
  }
  SharedState shared;
  shared.setInputs(in);
  InterfaceDevice device(*hw, shared, config);
  Printer printer;
  printer.hw = hw.get();
  device.setListener(&printer);
  std::thread ui(uiThread, &shared, in);
  ui.detach();  // blocked in getline; ends with the process

  const auto t0 = std::chrono::steady_clock::now();
  while (!g_stop) {
    device.step();
    if (g_stats.exchange(false)) {
      const SessionStats& s = device.session().stats();
      say("stats published=" + std::to_string(device.published()) +
          " connects=" + std::to_string(s.connects) + " disconnects=" + std::to_string(s.disconnects) +
          " time_syncs=" + std::to_string(s.time_syncs) + " bad_payloads=" +
          std::to_string(s.bad_payloads) + " frames_in=" +
          std::to_string(device.session().parserStats().frames));
    }
    if (duration > 0 && std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > duration)
      break;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  say("stats published=" + std::to_string(device.published()) +
      " connects=" + std::to_string(device.session().stats().connects) +
      " disconnects=" + std::to_string(device.session().stats().disconnects) +
      " time_syncs=" + std::to_string(device.session().stats().time_syncs));
  std::fflush(stdout);
  std::_Exit(0);  // the UI thread may still block on stdin
}
