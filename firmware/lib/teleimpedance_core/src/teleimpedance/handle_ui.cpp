#include "teleimpedance/handle_ui.h"

namespace teleimpedance {

HandleUi::HandleUi(SharedState& shared, const UiLayout& layout, const UiConfig& ui,
                   const FsrFilterConfig& fsr, const HapticConfig& haptic)
    : shared_(shared), ui_(layout, ui), fsr_t_(fsr), fsr_r_(fsr), haptic_(haptic) {}

UiActions HandleUi::tick(const UiReadings& r) {
  UiActions out;
  out.redraw = ui_.update(r.touching, r.x, r.y, r.now_ms);
  fsr_t_.update(r.fsr_translational, r.fsr_translational ? r.n_translational : 0);
  fsr_r_.update(r.fsr_rotational, r.fsr_rotational ? r.n_rotational : 0);

  const LinkSnapshot link = shared_.link();
  if (link.haptic_count != haptic_count_) {
    haptic_count_ = link.haptic_count;
    haptic_.command(link.haptic, r.now_ms);
  }
  if (link.disconnects != disconnects_) {  // the link dropped since the last tick
    disconnects_ = link.disconnects;
    haptic_.stop();
    out.redraw |= ui_.disableTeleop();
  }
  if (!link.connected) haptic_.stop();

  LinkStatus status = LinkStatus::kNoWifi;
  if (r.wifi_up) status = LinkStatus::kConnecting;
  if (link.connected) status = LinkStatus::kConnected;
  if (link.configured) status = link.synced ? LinkStatus::kSynced : LinkStatus::kConfigured;
  out.redraw |= status != status_;
  status_ = status;

  InterfaceInputs in;
  in.fsr_translational = fsr_t_.value();
  in.fsr_rotational = fsr_r_.value();
  in.scaling = ui_.state().slider;
  in.teleop_enabled = ui_.state().teleop_enabled;
  in.gripper_closed = ui_.state().gripper_closed;
  in.battery = r.battery;
  shared_.setInputs(in);

  out.vibration = haptic_.level(r.now_ms);
  return out;
}

}  // namespace teleimpedance
