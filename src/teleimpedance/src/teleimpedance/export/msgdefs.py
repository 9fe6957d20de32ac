"""The project's own message definitions (``teleimpedance_msgs``), copied as text.

The export runs on machines without ROS, where ``src/teleimpedance_msgs`` may not be around (a
plain ``pip install``). ``tests/test_export_msgdefs.py`` checks that these texts are identical to
the ``.msg`` files, so they cannot drift apart. Regenerate with
``python -m teleimpedance.export.msgdefs src/teleimpedance_msgs/msg``.
"""

from __future__ import annotations

import sys
from pathlib import Path

MSG_DEFINITIONS: dict[str, str] = {
    "teleimpedance_msgs/msg/GripperCommand": "# Gripper command (Franka Hand: two parallel fingers).\nHeader header\nbool closed       # true: grasp (close with the given force), false: open to width\nfloat64 width     # opening target when open: distance between the fingers [m, 0..0.08]\nfloat64 force     # grasp force when closed [N, 0..70]\n",
    "teleimpedance_msgs/msg/ImpedanceCommand": "# The VICES action: a desired end-effector pose and a diagonal Cartesian impedance.\n#\n# Frames: header.frame_id is the robot base (panda_link0). The pose is that of the\n# end-effector frame (panda_hand) expressed in the base frame; the six stiffness and\n# damping entries are along/about the axes of the base frame, in the order\n# x, y, z, rx, ry, rz (translations first, then rotations).\n#\n# Damping is the damping of a unit task-space inertia (1 kg, 1 kg m^2): the teleop sends\n# d = 2 zeta sqrt(k). The controller scales it by the arm's task-space inertia L (double\n# diagonalisation, D = L^1/2 diag(d/2) + diag(d/2) L^1/2 [N s/m, Nm s/rad]), so the damping\n# ratio is d / (2 sqrt(k)) on every axis whatever the arm's pose.\nHeader header\ngeometry_msgs/Pose pose   # desired end-effector pose in header.frame_id [m, unit quaternion x y z w]\nfloat64[6] stiffness      # x y z [N/m], rx ry rz [Nm/rad]\nfloat64[6] damping        # x y z [N s/m], rx ry rz [Nm s/rad], of a unit inertia (above)\n",
    "teleimpedance_msgs/msg/InterfaceState": "# What the hand-held interface (M5Stack Core2) reports, raw: the calibration of the\n# force-sensitive resistors (FSR) and the scaling map live on the host.\nHeader header\nuint16 fsr_translational  # FSR driving the translational stiffness [12-bit ADC counts, 0..4095]\nuint16 fsr_rotational     # FSR driving the rotational stiffness [12-bit ADC counts, 0..4095]\nfloat32 scaling           # motion-scaling slider position [1, 0..1]; mapped to a factor on the host\nbool teleop_enabled       # teleoperation toggle on the touch screen\nbool gripper_closed       # gripper toggle on the touch screen (true = closed)\nuint32 seq                # device-side message counter [1], increments by one per message\nfloat32 battery           # battery voltage [V]; 0 when unknown\n",
    "teleimpedance_msgs/msg/TaskStatus": "# Peg-in-hole task status, published by the simulation.\nHeader header\nstring phase              # scenario phase: reach, carry, align, insert, done (or \"\" if unknown)\nfloat64 insertion_depth   # depth of the peg's bottom face below the hole's rim [m]; <= 0 outside\nfloat64 lateral_error     # horizontal distance between peg and hole axes [m]\nbool peg_grasped          # the peg is between the closed fingers\nbool success              # insertion_depth >= the configured success depth\n",
    "teleimpedance_msgs/msg/TrackingStatus": "# Status of the ArUco cube tracker for one camera frame.\nHeader header               # stamp = the camera frame's stamp; frame_id = camera optical frame\nuint8 markers_detected      # markers of the cube found in the image [1]\nuint8 markers_used          # markers that passed the gates and entered the pose [1]\nint32[] marker_ids          # ids of the used markers\nfloat32[] weights           # their normalised weights alpha_i [1, sum 1]\nfloat32 reprojection_error  # RMS reprojection error of the used corners [px]\nbool valid                  # false: no pose this frame (lost, gated or ambiguous)\nfloat32 processing_time     # wall time spent on this frame [ms]\nstring reason               # why not valid (\"\" when valid): no markers | no consistent pose | reprojection error | ambiguous | gated, then \": \" and details\n",
}


def register_types(typestore: object) -> None:
    """Register the ``teleimpedance_msgs`` types in a rosbags typestore (for writing bags).

    Args:
        typestore: A ``rosbags.typesys`` store (e.g. ``get_typestore(Stores.ROS1_NOETIC)``).
    """
    from rosbags.typesys import get_types_from_msg

    types: dict = {}
    for name, text in MSG_DEFINITIONS.items():
        types.update(get_types_from_msg(text, name))
    typestore.register(types)  # type: ignore[attr-defined]


def render(msg_dir: Path) -> str:
    """The source of this module for the ``.msg`` files in ``msg_dir`` (the generator)."""
    lines = Path(__file__).read_text().split("MSG_DEFINITIONS: dict[str, str] = {")[0]
    body = [
        f'    "teleimpedance_msgs/msg/{p.stem}": {p.read_text()!r},'
        for p in sorted(msg_dir.glob("*.msg"))
    ]
    rest = Path(__file__).read_text().split("\n}\n", 1)[1]
    return lines + "MSG_DEFINITIONS: dict[str, str] = {\n" + "\n".join(body) + "\n}\n" + rest


if __name__ == "__main__":
    Path(__file__).write_text(render(Path(sys.argv[1])))
