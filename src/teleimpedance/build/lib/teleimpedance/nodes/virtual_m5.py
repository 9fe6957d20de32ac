"""virtual_m5: an emulated M5Stack Core2 handle speaking rosserial to m5_bridge over TCP."""

from __future__ import annotations

import os
import select
import sys
import threading
from dataclasses import dataclass
from typing import Any

import rospy
from std_msgs.msg import Float32

from teleimpedance.params import dataclass_from_params
from teleimpedance.ros.node import start_node
from teleimpedance.ros.params import private_params
from teleimpedance.rosserial.virtual_m5 import VirtualM5
from teleimpedance_msgs.msg import InterfaceState

KEY_HELP = """virtual_m5 keys:
  t  teleop on/off          g  gripper open/close
  +  scaling up (=)         -  scaling down
  q/a  translational FSR up/down    w/s  rotational FSR up/down
  0  both FSRs released     h  this help     x  quit the key reader (node keeps running)
  Ctrl-C  stop (inside roslaunch: the whole launch, as usual)"""


@dataclass(frozen=True)
class VirtualM5Config:
    """The node's parameters (defaults = config/virtual_m5.yaml, checked by a test)."""

    host: str = "127.0.0.1"
    port: int = 11411
    rate: float = 100.0
    reconnect_interval: float = 0.5
    connect_timeout: float = 3.0
    nodelay: bool = True
    frame_id: str = "m5"
    interactive: bool = False
    scaling: float = 0.5
    battery: float = 4.1
    scaling_step: float = 0.05
    fsr_step: int = 410

    @classmethod
    def from_params(cls) -> VirtualM5Config:
        """Read every ``~`` parameter once; raise ValueError naming the resolved parameter."""
        params, ns = private_params()
        config = dataclass_from_params(cls, params, ns)
        for key, ok, why in (
            ("port", 1 <= config.port <= 65535, "must be in 1..65535"),
            ("rate", config.rate > 0, "must be > 0 Hz"),
            ("reconnect_interval", config.reconnect_interval > 0, "must be > 0 s"),
            ("connect_timeout", config.connect_timeout > 0, "must be > 0 s"),
            ("scaling", 0.0 <= config.scaling <= 1.0, "must be in 0..1"),
            ("battery", config.battery >= 0.0, "must be >= 0 V"),
            ("scaling_step", 0.0 < config.scaling_step <= 1.0, "must be in (0, 1]"),
            ("fsr_step", 1 <= config.fsr_step <= 4095, "must be in 1..4095 counts"),
        ):
            if not ok:
                raise ValueError(
                    f"parameter {rospy.resolve_name('~' + key)} = {getattr(config, key)!r}: {why}"
                )
        return config


class VirtualM5Node:
    """The device emulator as a ROS node (the protocol side is ROS-free: rosserial.virtual_m5).

    Connects to ``~host``:``~port`` like the stock ArduinoTcpHardware client, announces publisher
    ``interface/state`` (InterfaceState, ``~rate`` Hz) and subscriber ``interface/haptic``
    (Float32), and reconnects forever.

    Subscribed topics:
        ``operator/interface_input`` (teleimpedance_msgs/InterfaceState): the raw values the
        device should report (fsr_translational, fsr_rotational, scaling, teleop_enabled,
        gripper_closed, battery; header and seq are ignored).

    Published topics:
        ``operator/haptic`` (std_msgs/Float32): every haptic intensity the device received.

    Parameters (defaults in config/virtual_m5.yaml):
        ~host (str, 127.0.0.1), ~port (int, 11411): the bridge.
        ~rate (float, Hz, 100): InterfaceState rate.
        ~reconnect_interval (float, s, 0.5), ~connect_timeout (float, s, 3.0).
        ~nodelay (bool, true): TCP_NODELAY.
        ~frame_id (str, "m5"): InterfaceState header frame.
        ~interactive (bool, false): read keys from the terminal (also ``--interactive``).
        ~scaling (float, 0..1, 0.5), ~battery (float, V, 4.1): initial slider and battery.
        ~scaling_step (float, 0.05), ~fsr_step (int, counts, 410): key increments.
    """

    def __init__(self, config: VirtualM5Config) -> None:
        self.config = config
        self._haptic_pub = rospy.Publisher("operator/haptic", Float32, queue_size=10)
        self.device = VirtualM5(
            config.host,
            config.port,
            state_md5=InterfaceState._md5sum,
            haptic_md5=Float32._md5sum,
            rate_hz=config.rate,
            reconnect_interval=config.reconnect_interval,
            connect_timeout=config.connect_timeout,
            nodelay=config.nodelay,
            frame_id=config.frame_id,
            on_haptic=self._on_haptic,
        )
        self.device.set_inputs(scaling=config.scaling, battery=config.battery)
        rospy.Subscriber("operator/interface_input", InterfaceState, self._on_input, queue_size=10)
        rospy.on_shutdown(self.device.stop)
        self.device.start()
        rospy.loginfo(f"virtual_m5: connecting to {config.host}:{config.port}")

    def _on_haptic(self, value: float) -> None:
        try:
            self._haptic_pub.publish(Float32(value))
        except rospy.ROSException:
            pass

    def _on_input(self, msg: InterfaceState) -> None:
        self.device.set_inputs(
            fsr_translational=msg.fsr_translational,
            fsr_rotational=msg.fsr_rotational,
            scaling=msg.scaling,
            teleop_enabled=msg.teleop_enabled,
            gripper_closed=msg.gripper_closed,
            battery=msg.battery,
        )

    def handle_key(self, key: str) -> bool:
        """Apply one key press; False for the quit key. Unknown keys are ignored."""
        cur = self.device.inputs
        step, fsr = self.config.scaling_step, self.config.fsr_step
        changes: dict[str, Any] = {
            "t": {"teleop_enabled": not cur.teleop_enabled},
            "g": {"gripper_closed": not cur.gripper_closed},
            "+": {"scaling": cur.scaling + step},
            "=": {"scaling": cur.scaling + step},
            "-": {"scaling": cur.scaling - step},
            "q": {"fsr_translational": cur.fsr_translational + fsr},
            "a": {"fsr_translational": cur.fsr_translational - fsr},
            "w": {"fsr_rotational": cur.fsr_rotational + fsr},
            "s": {"fsr_rotational": cur.fsr_rotational - fsr},
            "0": {"fsr_translational": 0, "fsr_rotational": 0},
        }.get(key, {})
        if key == "x":
            return False
        if key == "h":
            self._print(KEY_HELP)
        if changes:
            new = self.device.set_inputs(**changes)
            self._print(
                f"teleop={'on' if new.teleop_enabled else 'off'} "
                f"gripper={'closed' if new.gripper_closed else 'open'} scaling={new.scaling:.2f} "
                f"fsr_t={new.fsr_translational} fsr_r={new.fsr_rotational} "
                f"link={'up' if self.device.device.configured else 'down'}"
            )
        return True

    @staticmethod
    def _print(text: str) -> None:
        print(text, flush=True)  # cbreak keeps output processing: "\n" is a new line

    def run_keyboard(self) -> None:
        """Read single keys from the terminal (cbreak mode, restored on exit).

        cbreak, not raw: keys arrive one at a time without echo, but the terminal keeps its output
        processing (newline -> CR LF), so the log lines of every other node in the same terminal
        (roslaunch) are not staircased, and Ctrl-C stays a signal to the terminal's foreground
        process: inside roslaunch that stops the whole launch, not only this reader.
        """
        if not sys.stdin.isatty():
            rospy.logwarn("virtual_m5: ~interactive needs a terminal on stdin; keys disabled")
            return
        import termios
        import tty

        fd = sys.stdin.fileno()
        saved = termios.tcgetattr(fd)
        self._print(KEY_HELP)
        rospy.on_shutdown(lambda: termios.tcsetattr(fd, termios.TCSADRAIN, saved))
        try:
            tty.setcbreak(fd)
            while not rospy.is_shutdown():
                ready, _, _ = select.select([fd], [], [], 0.1)
                if not ready:
                    continue
                key = os.read(fd, 1).decode(errors="ignore")
                if key == "\x04":  # Ctrl-D: stop the node (Ctrl-C is a signal, see above)
                    rospy.signal_shutdown("Ctrl-D in the virtual_m5 terminal")
                    break
                if not self.handle_key(key):
                    break
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def main() -> None:
    args = start_node(
        "virtual_m5",
        VirtualM5Node.__doc__,
        lambda p: p.add_argument(
            "--interactive", action="store_true", help="read keys from the terminal (~interactive)"
        ),
    )
    try:
        config = VirtualM5Config.from_params()
    except ValueError as exc:
        rospy.logfatal(str(exc))
        raise SystemExit(2) from None
    node = VirtualM5Node(config)
    if config.interactive or args.interactive:
        threading.Thread(target=node.run_keyboard, name="virtual_m5_keys", daemon=True).start()
    rospy.spin()
