"""``calibrate_camera_extrinsics``: measure T_WhC from a marker lying on the table.

Print the table marker (``make_cube_sheet --table-marker-id 10``), lay it flat where
``human_world`` should be (its centre becomes the origin, z up out of the table, x to the right and
y towards the top of the printed page), and run with the camera in its final place:

    rosrun teleimpedance calibrate_camera_extrinsics --device 0 \
        --calibration ~/.ros/camera_info/camera.yaml --marker-id 10 --marker-length 0.15 \
        -o $(rospack find teleimpedance)/config/camera_extrinsics.yaml

or from saved images: ``--images a.png b.png ...``. The camera must not be in use by another
process (stop the webcam node first). ``--marker-pose x y z roll pitch yaw`` (m, deg) places the
marker elsewhere in human_world.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from teleimpedance.tracking.camera_model import CameraModel, CameraModelError
from teleimpedance.tracking.extrinsics import Extrinsics, ExtrinsicsError, measure_extrinsics
from teleimpedance.tracking.geometry import make_T


def _device_frames(device: str, count: int) -> Iterator[np.ndarray]:
    source: int | str = int(device) if device.isdigit() else device
    cap = cv2.VideoCapture(source)
    if not cap.isOpened():
        raise ExtrinsicsError(f"cannot open camera device {device!r}")
    try:
        for _ in range(5):  # let the exposure settle
            cap.read()
        got = 0
        misses = 0
        while got < count:
            ok, frame = cap.read()
            if not ok:
                misses += 1
                if misses > 20:
                    raise ExtrinsicsError(f"camera {device!r} stopped delivering frames")
                continue
            got += 1
            yield frame
    finally:
        cap.release()


def _image_frames(paths: Sequence[str]) -> Iterator[np.ndarray]:
    for path in paths:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise ExtrinsicsError(f"cannot read image {path}")
        yield img


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Measure the camera pose T_WhC from a table marker"
    )
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--device", help="camera device index or path")
    src.add_argument("--images", nargs="+", help="image files instead of a camera")
    parser.add_argument(
        "--calibration", help="ROS calibration YAML of the camera (default: nominal fx=600 pinhole)"
    )
    parser.add_argument("--marker-id", type=int, default=10)
    parser.add_argument("--marker-length", type=float, default=0.15, help="black side [m]")
    parser.add_argument("--dictionary", default="DICT_4X4_50")
    parser.add_argument("--frames", type=int, default=30, help="camera frames to average")
    parser.add_argument(
        "--marker-pose",
        type=float,
        nargs=6,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="the marker's pose in human_world [m, deg] (default: the marker defines it)",
    )
    parser.add_argument("--child-frame", default="camera", help="camera optical frame name")
    parser.add_argument("-o", "--output", help="write camera_extrinsics.yaml here")
    args = parser.parse_args(argv)
    try:
        if args.images:
            frames = list(_image_frames(args.images))
        else:
            frames = list(_device_frames(args.device, args.frames))
        if args.calibration:
            model = CameraModel.from_ros_yaml(args.calibration)
        else:
            h, w = frames[0].shape[:2]
            print("warning: no --calibration, using a nominal fx=600 pinhole", file=sys.stderr)
            model = CameraModel.pinhole(w, h)
        T_WhM = None
        if args.marker_pose:
            x, y, z, roll, pitch, yaw = args.marker_pose
            T_WhM = make_T(Rotation.from_euler("xyz", [roll, pitch, yaw], degrees=True), [x, y, z])
        est = measure_extrinsics(
            frames,
            model.K,
            model.D,
            args.dictionary,
            args.marker_id,
            args.marker_length,
            T_WhM,
            min_frames=min(5, len(frames)),
        )
    except (ExtrinsicsError, CameraModelError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    ext = Extrinsics(est.T_WhC, "human_world", args.child_frame)
    p = est.T_WhC[:3, 3]
    print(
        f"T_WhC from {est.frames_used} images: camera at {p.round(4).tolist()} m, "
        f"{np.linalg.norm(p):.3f} m from the origin; spread {est.position_spread * 1e3:.2f} mm, "
        f"{est.rotation_spread_deg:.2f} deg; reprojection {est.reprojection_error:.2f} px"
    )
    if args.output:
        ext.write_yaml(
            args.output,
            "Camera pose in human_world, measured by calibrate_camera_extrinsics from table marker\n"
            f"{args.dictionary} id {args.marker_id} ({args.marker_length * 1e3:.1f} mm), "
            f"{est.frames_used} images.\n"
            "T_WhC: translation [m], quaternion_xyzw [1]",
        )
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
