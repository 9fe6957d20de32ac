#include "settings_store.h"

#include <Preferences.h>

namespace settings_store {

void load(teleimpedance::Settings& s) {
  Preferences prefs;
  prefs.begin("teleimp", true);
  prefs.getString("ssid", s.ssid, sizeof(s.ssid));
  prefs.getString("password", s.password, sizeof(s.password));
  prefs.getString("host", s.host, sizeof(s.host));
  s.port = prefs.getUShort("port", 11411);
  s.scaling.min = prefs.getFloat("scale_min", s.scaling.min);
  s.scaling.max = prefs.getFloat("scale_max", s.scaling.max);
  s.scaling.map = prefs.getUChar("scale_map", 0) == 1 ? teleimpedance::ScalingMap::kGeometric
                                                       : teleimpedance::ScalingMap::kLinear;
  prefs.end();
}

void save(const teleimpedance::Settings& s) {
  Preferences prefs;
  prefs.begin("teleimp", false);
  prefs.putString("ssid", s.ssid);
  prefs.putString("password", s.password);
  prefs.putString("host", s.host);
  prefs.putUShort("port", s.port);
  prefs.putFloat("scale_min", s.scaling.min);
  prefs.putFloat("scale_max", s.scaling.max);
  prefs.putUChar("scale_map", s.scaling.map == teleimpedance::ScalingMap::kGeometric ? 1 : 0);
  prefs.end();
}

}  // namespace settings_store
