// M5Stack Core2 tele-impedance handle. Everything lives in app.cpp and lib/teleimpedance_core.
#include <Arduino.h>

#include "app.h"

void setup() { app::setup(); }

void loop() { app::loop(); }
