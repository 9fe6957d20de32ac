"""``./catkin_ws.sh demo``: the scripted, headless end-to-end demonstration.

Starts ``launch/sim.launch`` (scripted operator, virtual camera, virtual M5, recording on, the
operator's screen) with ``roslaunch`` on a free master port, watches ``sim/task`` until the peg is
in the hole and the expert has switched teleop off (the recorder then closes the bag), saves a
screenshot of the operator's screen, stops the launch, exports the bag to a dataset and plots it.
Fails loudly (exit code 1) on a timeout, a launch that dies or a failed export.

    python -m teleimpedance.demo [--seed N] [--timeout S] [--output-dir DIR] [--no-export]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleimpedance.processes import free_port, master_env, stop_process


def workspace_root() -> Path:
    """The workspace (TELEIMPEDANCE_ROOT, set by catkin_ws.sh, else found from this file)."""
    env = os.environ.get("TELEIMPEDANCE_ROOT")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "catkin_ws.sh").exists():
            return parent
    return Path.cwd()


@dataclass
class Watch:
    """What the demo sees of the running system (filled by rospy callbacks)."""

    success: bool = False
    depth: float = 0.0
    max_depth: float = 0.0
    phase: str = ""
    operator_phase: str = ""
    recording: bool | None = None
    recorder_path: str = ""
    demos_recorded: int = 0
    max_force: float = 0.0
    screen: np.ndarray | None = None
    screen_at_success: np.ndarray | None = None
    t_success: float | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


class Launch:
    """``roslaunch`` as a subprocess in its own session, with its own master port and log file."""

    def __init__(
        self,
        args: list[str],
        env: dict[str, str],
        log: Path,
        program: Sequence[str] = ("roslaunch",),
    ) -> None:
        self.env = env
        self.log_path = log
        self._log = open(log, "wb")
        self.process = subprocess.Popen(
            [*program, *args],
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 25.0) -> None:
        stop_process(self.process, signal.SIGINT, timeout)
        self._log.close()

    def tail(self, n: int = 30) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


def ros_env(master_port: int, ros_home: Path) -> dict[str, str]:
    """Environment for processes that talk to the demo's own master."""
    return master_env(f"http://127.0.0.1:{master_port}", ros_home)


def wait_master(uri: str, timeout: float) -> None:
    """Until the master at ``uri`` answers and the launch's parameters are on it: a node of this
    process started before ``/use_sim_time`` is set would run on the wall clock, not the sim's."""
    import rosgraph

    master = rosgraph.Master("/demo_wait", master_uri=uri)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if master.hasParam("/use_sim_time"):
                return
        except Exception:
            pass  # not up yet
        time.sleep(0.2)
    raise TimeoutError(f"no ROS master with the launch's parameters at {uri} after {timeout} s")


def start_scripted_session(launch_args: Sequence[str], log: Path, ros_home: Path) -> Launch:
    """``launch/sim.launch`` with the scripted operator, on a free master port and a free M5 port.

    Also points this process at that master (ROS_MASTER_URI etc.), so it can init a rospy node
    once :func:`wait_master` returns. ``launch.env`` is the environment of the launch.
    """
    port = free_port()
    env = ros_env(port, ros_home)
    args = [
        "-p",
        str(port),
        str(workspace_root() / "launch" / "sim.launch"),
        "operator:=scripted",
        f"m5_port:={free_port()}",
        *launch_args,
    ]
    launch = Launch(args, env, log)
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_HOSTNAME", "ROS_HOME")})
    os.environ.pop("ROS_IP", None)
    return launch


def subscribe(watch: Watch) -> list[Any]:
    """The demo's own subscriptions (the caller has initialised rospy)."""
    import rospy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import Image
    from std_msgs.msg import String

    from teleimpedance_msgs.msg import TaskStatus

    def on_task(msg: Any) -> None:
        with watch.lock:
            watch.depth = float(msg.insertion_depth)
            watch.max_depth = max(watch.max_depth, watch.depth)
            watch.phase = msg.phase
            if msg.success and not watch.success:
                watch.success = True
                watch.t_success = time.monotonic()

    def on_screen(msg: Any) -> None:
        img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.step)[:, : 3 * msg.width]
        img = img.reshape(msg.height, msg.width, 3).copy()
        with watch.lock:
            watch.screen = img
            # The screenshot: the operator's screen shortly after the peg went in.
            if watch.t_success is not None and watch.screen_at_success is None:
                watch.screen_at_success = img

    def on_phase(msg: Any) -> None:
        with watch.lock:
            watch.operator_phase = msg.data

    def on_recorder(msg: Any) -> None:
        try:
            st = json.loads(msg.data)
        except ValueError:
            return
        with watch.lock:
            watch.recording = bool(st.get("recording", False))
            if st.get("path"):
                watch.recorder_path = str(st["path"])
            watch.demos_recorded = int(st.get("demos", 0) or 0)

    def on_wrench(msg: Any) -> None:
        f = msg.wrench.force
        norm = float(np.sqrt(f.x * f.x + f.y * f.y + f.z * f.z))
        with watch.lock:
            watch.max_force = max(watch.max_force, norm)

    return [
        rospy.Subscriber("/sim/task", TaskStatus, on_task, queue_size=5),
        rospy.Subscriber("/feedback/image", Image, on_screen, queue_size=1, buff_size=2**22),
        rospy.Subscriber("/operator/phase", String, on_phase, queue_size=5),
        rospy.Subscriber("/recorder/status", String, on_recorder, queue_size=5),
        rospy.Subscriber("/robot/wrench", WrenchStamped, on_wrench, queue_size=50),
    ]


def run_tool(args: list[str], env: dict[str, str], log: Path) -> int:
    with open(log, "ab") as out:
        return subprocess.run(args, env=env, stdout=out, stderr=subprocess.STDOUT).returncode


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="demo", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seed", type=int, default=-1, help="start-pose and operator seed (-1: nominal)"
    )
    parser.add_argument("--timeout", type=float, default=150.0, help="wall-clock limit [s]")
    parser.add_argument(
        "--output-dir", type=Path, default=None, help="default: demos/ of the workspace"
    )
    parser.add_argument("--no-export", action="store_true", help="skip the dataset export and plot")
    parser.add_argument("--rviz", action="store_true", help="also start rviz (needs a display)")
    parser.add_argument(
        "--launch-arg", action="append", default=[], help="extra NAME:=VALUE for sim.launch"
    )
    args = parser.parse_args(argv)

    t_start = time.monotonic()
    root = workspace_root()
    out_root = (args.output_dir or root / "demos").resolve()
    run_dir = out_root / time.strftime(f"run_%Y%m%d_%H%M%S_seed{args.seed}")
    run_dir.mkdir(parents=True, exist_ok=True)
    bag_dir = run_dir / "bags"
    bag_dir.mkdir(exist_ok=True)
    ros_home = root / "build" / "demo_ros_home"
    ros_home.mkdir(parents=True, exist_ok=True)
    launch_args = [
        "record:=true",
        "gui:=true",
        f"rviz:={'true' if args.rviz else 'false'}",
        f"seed:={args.seed}",
        f"output_dir:={bag_dir}",
        *args.launch_arg,
    ]
    launch = start_scripted_session(launch_args, run_dir / "roslaunch.log", ros_home)
    env = launch.env
    print(
        f"demo: roslaunch sim.launch (master {env['ROS_MASTER_URI']}, seed {args.seed}); "
        f"log {run_dir / 'roslaunch.log'}"
    )
    watch = Watch()
    ok = False
    why = ""
    try:
        wait_master(env["ROS_MASTER_URI"], 30.0)
        import rospy

        rospy.init_node("demo", anonymous=True, disable_signals=True)
        subs = subscribe(watch)
        deadline = t_start + args.timeout
        last_print = 0.0
        t_done: float | None = None
        while True:
            now = time.monotonic()
            if not launch.alive():
                why = f"roslaunch exited with {launch.process.returncode}"
                break
            with watch.lock:
                success, phase, op_phase = watch.success, watch.phase, watch.operator_phase
                recording, depth = watch.recording, watch.depth
            if now - last_print > 10.0:
                last_print = now
                print(
                    f"demo: t={now - t_start:5.1f} s  task phase={phase or '-'}  operator={op_phase or '-'}"
                    f"  depth={1000 * max(depth, 0):.0f} mm  recording={recording}"
                )
            if success and op_phase == "done" and t_done is None:
                t_done = now
            # Done: inserted, the expert switched teleop off and the recorder closed the bag
            # (or, if the recorder says nothing, a few seconds after the end).
            if t_done is not None and (recording is False or now - t_done > 8.0):
                ok = True
                break
            if now > deadline:
                why = (
                    f"timeout after {args.timeout:.0f} s: task phase {phase or '-'}, operator "
                    f"{op_phase or '-'}, depth {1000 * depth:.0f} mm, success {success}"
                )
                break
            time.sleep(0.1)
        time.sleep(0.5)
        for sub in subs:
            sub.unregister()
    except Exception as err:  # the demo must say what went wrong, whatever it was
        why = f"{type(err).__name__}: {err}"
    finally:
        with watch.lock:
            screen = (
                watch.screen_at_success if watch.screen_at_success is not None else watch.screen
            )
        launch.stop()

    png = run_dir / "feedback_screen.png"
    if screen is not None:
        import cv2

        cv2.imwrite(str(png), screen)
    bags = sorted([*bag_dir.glob("*.bag"), *bag_dir.glob("*.bag.active")])
    if not ok:
        print(f"demo: FAILED: {why}", file=sys.stderr)
        print(launch.tail(25), file=sys.stderr)
        print(f"demo: launch log {launch.log_path}; bags {[str(b) for b in bags]}", file=sys.stderr)
        failure = {
            "success": False,
            "why": why,
            "insertion_depth": watch.max_depth,
            "seed": args.seed,
        }
        (run_dir / "summary.json").write_text(json.dumps(failure, indent=2))
        return 1

    dataset_dir = run_dir / "dataset"
    plot_png = run_dir / "demo_plot.png"
    tool_log = run_dir / "export.log"
    exported: list[Path] = []
    if not args.no_export and bags:
        rc = run_tool(
            [
                sys.executable,
                "-m",
                "teleimpedance.export",
                *map(str, bags),
                "-o",
                str(dataset_dir),
                "--no-progress",
            ],
            env,
            tool_log,
        )
        exported = sorted(dataset_dir.glob("*.npz")) if dataset_dir.exists() else []
        if rc != 0 or not exported:
            print(f"demo: FAILED: dataset export returned {rc}; see {tool_log}", file=sys.stderr)
            return 1
        code = (
            "import sys; from teleimpedance.export.plot import main; sys.exit(main(sys.argv[1:]))"
        )
        rc = run_tool(
            [sys.executable, "-c", code, str(exported[0]), "-o", str(plot_png)], env, tool_log
        )
        if rc != 0 or not plot_png.exists():
            print(f"demo: FAILED: plot returned {rc}; see {tool_log}", file=sys.stderr)
            return 1
    if not bags:
        print(f"demo: FAILED: no bag was recorded in {bag_dir}", file=sys.stderr)
        return 1

    wall = time.monotonic() - t_start
    summary = {
        "success": True,
        "insertion_depth": watch.max_depth,
        "final_depth": watch.depth,
        "max_force": watch.max_force,
        "bags": [str(b) for b in bags],
        "dataset": [str(p) for p in exported],
        "plot": str(plot_png) if exported else "",
        "screen": str(png) if screen is not None else "",
        "wall_time": wall,
        "seed": args.seed,
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"demo: bag:      {', '.join(map(str, bags))}")
    if exported:
        print(f"demo: dataset:  {', '.join(map(str, exported))}")
        print(f"demo: plot:     {plot_png}")
    print(f"demo: screen:   {png if screen is not None else '(no feedback image received)'}")
    print(f"demo: summary:  {run_dir / 'summary.json'}")
    print(f"demo: peak contact force {watch.max_force:.1f} N; wall time {wall:.0f} s")
    print(f"success: the peg is in the hole, insertion depth {1000 * watch.max_depth:.1f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
