// The Core2 application: settings, WiFi, the ROS task and the UI/sensor task (Arduino loop()).
#pragma once

namespace app {
void setup();
void loop();
}  // namespace app
