#include "wifi_tcp_hardware.h"

bool WifiTcpHardware::connect() {
  if (WiFi.status() != WL_CONNECTED) return false;
  client_.stop();
  // Bounded attempt: the ROS task owns the socket, the UI keeps running in its own task.
  if (!client_.connect(host_, port_, timeout_ms_)) return false;
  client_.setNoDelay(true);  // one frame per segment, no Nagle delay
  return true;
}

int WifiTcpHardware::read(uint8_t* buffer, size_t capacity) {
  const int available = client_.available();
  if (available <= 0) return client_.connected() ? 0 : -1;
  const size_t n = static_cast<size_t>(available) < capacity ? static_cast<size_t>(available) : capacity;
  const int got = client_.read(buffer, n);
  return got < 0 ? -1 : got;
}

bool WifiTcpHardware::write(const uint8_t* data, size_t length) {
  // One write per frame: WiFiClient sends it as one segment when it fits the MSS.
  return client_.write(data, length) == length;
}
