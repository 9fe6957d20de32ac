// teleimpedance::Settings persisted in the ESP32's NVS (Preferences namespace "teleimp").
#pragma once

#include "teleimpedance/console.h"

namespace settings_store {
void load(teleimpedance::Settings& settings);
void save(const teleimpedance::Settings& settings);
}  // namespace settings_store
