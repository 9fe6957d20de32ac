#!/usr/bin/env bash
# The workspace's one entry point: ./catkin_ws.sh --help for the commands.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$ROOT/.venv"
LEARN_VENV="$ROOT/.venv-learn"
SYSTEM_PYTHON=/usr/bin/python3

# Debian's own ROS 1 packages (never packages.ros.org) and the tools the tests and nodes use.
APT_PACKAGES=(
  ros-core catkin python3-catkin-pkg python3-catkin ros-message-generation ros-message-runtime
  python3-rospy python3-rosbag python3-roslaunch python3-rostopic python3-rosnode python3-rostest
  python3-rosmaster python3-rosparam python3-rosservice python3-rosmsg rosout rosbash
  libstd-msgs-dev libgeometry-msgs-dev libsensor-msgs-dev ros-std-msgs ros-geometry-msgs ros-sensor-msgs
  python3-std-msgs python3-std-srvs python3-geometry-msgs python3-sensor-msgs
  python3-visualization-msgs python3-diagnostic-msgs python3-rosgraph-msgs
  python3-tf2-ros python3-tf2-msgs ros-robot-state-publisher rviz ros-camera-calibration
  python3-venv python3-dev python3-setuptools cmake make g++ xvfb
  # trixie's catkin only recommends these (setup installs --no-install-recommends): ros-environment
  # sets ROS_PACKAGE_PATH in devel/setup.bash, paramiko runs roslaunch's remote machines.
  ros-environment python3-paramiko
  ffmpeg
)
# Installed where the release has them: trixie's rviz (Qt 6) loads its SVG icons through this
# plugin, which is only a recommend there (bookworm's rviz depends on libqt5svg5 directly).
OPTIONAL_APT_PACKAGES=(qt6-svg-plugins)

log() { printf '[catkin_ws] %s\n' "$*" >&2; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"
  elif command -v sudo >/dev/null 2>&1; then sudo "$@"
  else log "need root to run: $*"; exit 1
  fi
}

apt_installed() {
  dpkg-query -W -f='${Status}\n' "$1" 2>/dev/null | grep -q '^install ok installed$'
}

missing_apt_packages() {
  local pkg
  for pkg in "${APT_PACKAGES[@]}"; do
    apt_installed "$pkg" || printf '%s\n' "$pkg"
  done
}

missing_optional_apt_packages() {
  # Only those this release offers (apt-cache show fails for a name it does not know).
  local pkg
  for pkg in "${OPTIONAL_APT_PACKAGES[@]}"; do
    apt_installed "$pkg" && continue
    apt-cache show "$pkg" >/dev/null 2>&1 && printf '%s\n' "$pkg"
  done
  return 0
}

requirements_stamp() {
  # Changes when the pins of requirements file $1 or the interpreter change, so pip only runs
  # when there is work.
  { cat "$1"; "$SYSTEM_PYTHON" -VV; } | sha256sum | cut -d' ' -f1
}

pip_in() {
  # pip of venv $1, quietly; the rest are pip's arguments.
  local venv="$1"
  shift
  "$venv/bin/python" -m pip install -q --disable-pip-version-check "$@"
}

install_package_editable() {
  # The package itself into venv $1 (its console scripts on the venv's PATH).
  pip_in "$1" --no-deps --no-build-isolation -e "$ROOT/src/teleimpedance"
}

cmd_setup() {
  local missing
  missing="$(missing_apt_packages; missing_optional_apt_packages)"
  if [ -n "$missing" ]; then
    as_root env DEBIAN_FRONTEND=noninteractive apt-get update -q
    # After the update: a fresh machine's package lists only now know the optional packages.
    missing="$(missing_apt_packages; missing_optional_apt_packages)"
    log "installing Debian packages: $(echo "$missing" | tr '\n' ' ')"
    # shellcheck disable=SC2086
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $missing
  fi

  if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c 'import rospy' 2>/dev/null; then
    log "creating $VENV from $SYSTEM_PYTHON (with system site packages, for rospy)"
    rm -rf "$VENV"
    "$SYSTEM_PYTHON" -m venv --system-site-packages "$VENV"
  fi

  local stamp="$VENV/.requirements.sha256" want
  want="$(requirements_stamp "$ROOT/requirements.txt")"
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    log "pip install -r requirements.txt (pybullet builds from source where no wheel exists)"
    pip_in "$VENV" -r "$ROOT/requirements.txt"
    echo "$want" >"$stamp"
  fi

  # The tools on PATH (teleimpedance-export, -plot, -replay, -check-impedance, -generate), as an editable install.
  if [ ! -x "$VENV/bin/teleimpedance-export" ] || [ ! -x "$VENV/bin/teleimpedance-check-impedance" ] \
    || [ ! -x "$VENV/bin/teleimpedance-generate" ]; then
    log "pip install --no-deps -e src/teleimpedance (console scripts)"
    install_package_editable "$VENV"
  fi
}

cmd_setup_learn() {
  # A venv of its own (no system site packages): lerobot's pins (torch<2.11, opencv<4.13) and
  # robomimic's numpy<2 conflict with the workspace venv's. Tests run their checks with its python.
  if [ ! -x "$LEARN_VENV/bin/python" ]; then
    log "creating $LEARN_VENV from $SYSTEM_PYTHON"
    "$SYSTEM_PYTHON" -m venv "$LEARN_VENV"
  fi
  local stamp="$LEARN_VENV/.requirements.sha256" want
  want="$(requirements_stamp "$ROOT/requirements-learn.txt")"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    return 0
  fi
  local with_deps no_deps
  with_deps="$(mktemp)"; no_deps="$(mktemp)"
  grep -v -- '# --no-deps' "$ROOT/requirements-learn.txt" >"$with_deps"
  grep -- '# --no-deps' "$ROOT/requirements-learn.txt" | sed 's/#.*//' >"$no_deps"
  log "pip install -r requirements-learn.txt into $LEARN_VENV (torch, lerobot: several GB the first time)"
  pip_in "$LEARN_VENV" -r "$with_deps"
  pip_in "$LEARN_VENV" --no-deps -r "$no_deps"
  install_package_editable "$LEARN_VENV"
  rm -f "$with_deps" "$no_deps"
  echo "$want" >"$stamp"
}

build_inputs_newer_than() {
  # Any package manifest, CMake file, setup.py or message newer than the stamp means a rebuild.
  find "$ROOT/src" \( -name package.xml -o -name CMakeLists.txt -o -name setup.py \
    -o -name '*.msg' -o -name '*.srv' \) -newer "$1" -print -quit 2>/dev/null | grep -q .
}

cmd_build() {
  local stamp="$ROOT/devel/.built"
  if [ -f "$stamp" ] && ! build_inputs_newer_than "$stamp" && [ "${1:-}" != "--force" ]; then
    return 0
  fi
  log "catkin_make"
  (
    cd "$ROOT"
    set +u
    # shellcheck disable=SC1091
    [ -f /opt/ros/noetic/setup.bash ] && source /opt/ros/noetic/setup.bash
    # PYTHON_EXECUTABLE for bookworm's catkin; trixie's finds Python with CMake's FindPython,
    # which reads Python_EXECUTABLE (without it the node wrappers get /usr/bin/python3: no cv2).
    catkin_make -DPYTHON_EXECUTABLE="$VENV/bin/python" -DPython_EXECUTABLE="$VENV/bin/python" \
      -DPython3_EXECUTABLE="$VENV/bin/python" -DCATKIN_ENABLE_TESTING=OFF \
      -DCMAKE_BUILD_TYPE=Release >"$ROOT/build.log" 2>&1 || { tail -40 "$ROOT/build.log" >&2; exit 1; }
  )
  # Compile the tracker's and the camera rasteriser's numba kernels into their on-disk cache now,
  # not at a node's first frame.
  log "compiling the tracker's and the rasteriser's kernels"
  "$VENV/bin/python" -c 'import teleimpedance.tracking.tracker, teleimpedance.sim.raster' || exit 1
  touch "$stamp"
}

ensure_ready() {
  cmd_setup
  cmd_build
}

install_test_sshd() {
  # tests/test_two_machines.py runs its own sshd in a network namespace (ip netns). Installed
  # only where no init system would start the package's service on port 22 (containers, CI);
  # elsewhere that test is skipped unless openssh-server is there already.
  local missing=() pkg
  for pkg in openssh-server iproute2; do apt_installed "$pkg" || missing+=("$pkg"); done
  [ ${#missing[@]} -eq 0 ] && return 0
  if [ -d /run/systemd/system ]; then
    log "not installed: ${missing[*]}: tests/test_two_machines.py will be skipped"
    return 0
  fi
  log "installing ${missing[*]} for tests/test_two_machines.py (no init system: nothing starts)"
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    "${missing[@]}" || {
    as_root env DEBIAN_FRONTEND=noninteractive apt-get update -q
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      "${missing[@]}"
  }
}

cmd_test_ready() {
  cmd_setup
  cmd_setup_learn
  install_test_sshd
  cmd_build
}

source_workspace() {
  set +u
  # shellcheck disable=SC1091
  source "$ROOT/devel/setup.bash"
  set -u
  export PATH="$VENV/bin:$PATH"
  export VIRTUAL_ENV="$VENV"
  export TELEIMPEDANCE_ROOT="$ROOT"
  # Nodes run by path from nodes/ use "#!/usr/bin/env python3": the venv's python must win.
  hash -r
}

cmd_test() {
  cmd_test_ready
  source_workspace
  cd "$ROOT"
  log "ruff check"
  ruff check .
  log "pytest"
  local rc=0
  python -m pytest "$@" || rc=$?
  if [ "$rc" -eq 5 ]; then
    log "pytest ran no tests: that is a failure"
    exit 1
  fi
  exit "$rc"
}

cmd_demo() {
  ensure_ready
  source_workspace
  cd "$ROOT"
  exec python -m teleimpedance.demo "$@"
}

two_machine_env() {
  # operator_address:=A robot_address:=B (launch/machines.launch): this host is A. The master and
  # the nodes started here must be reachable from B, so ROS_MASTER_URI and ROS_IP (or
  # ROS_HOSTNAME) point at A unless they already name a reachable host.
  local arg operator="" robot="" port="" previous=""
  # is_loopback, ros_master_on, ros_own_address: shared with launch/env_loader.sh.
  # shellcheck source=launch/ros_address.sh
  . "$ROOT/launch/ros_address.sh"
  for arg in "$@"; do
    case "$arg" in
      operator_address:=*) operator="${arg#operator_address:=}" ;;
      robot_address:=*) robot="${arg#robot_address:=}" ;;
      --port=*) port="${arg#--port=}" ;;
    esac
    case "$previous" in -p | --port) port="$arg" ;; esac
    previous="$arg"
  done
  is_loopback "$robot" && is_loopback "$operator" && return 0
  if is_loopback "$operator"; then
    log "robot_address:=$robot is another host: also give operator_address:=<this host's address as $robot reaches it>"
    exit 2
  fi
  ros_master_on "$operator"
  # roslaunch -p PORT starts the master there: the remote side must look there too.
  [ -z "$port" ] || export ROS_MASTER_URI="${ROS_MASTER_URI%%://*}://$operator:$port"
  ros_own_address "$operator"
  log "two machines: ROS_MASTER_URI=$ROS_MASTER_URI ROS_IP=${ROS_IP:-} ROS_HOSTNAME=${ROS_HOSTNAME:-}"
}

cmd_launch() {
  [ $# -ge 1 ] || { log "usage: $0 launch NAME [ARGS...]"; exit 2; }
  local name="$1"; shift
  local file="$ROOT/launch/$name.launch"
  [ -f "$file" ] || { log "no such launch file: launch/$name.launch"; exit 2; }
  ensure_ready
  source_workspace
  two_machine_env "$@"
  exec roslaunch "$file" "$@"
}

cmd_shell() {
  ensure_ready
  source_workspace
  log "workspace sourced; exit to leave"
  exec bash -i
}

cmd_run() {
  ensure_ready
  source_workspace
  exec "$@"
}

cmd_check() {
  # The three things a fresh trixie machine got wrong (docs/install.md); one line each.
  local failed=0 f interp rpp found qt plugin
  [ -d "$ROOT/devel/lib/teleimpedance" ] || { log "not built yet: ./catkin_ws.sh build"; exit 1; }
  for f in "$ROOT"/src/teleimpedance/nodes/*; do
    f="$ROOT/devel/lib/teleimpedance/$(basename "$f")"
    interp="$(head -n1 "$f" 2>/dev/null | sed 's/^#! *//; s/ .*//')"
    if [ "$interp" != "$VENV/bin/python" ]; then
      log "FAIL node wrapper $(basename "$f") runs ${interp:-nothing}, not $VENV/bin/python (catkin ignored Python_EXECUTABLE?)"
      failed=1
    fi
  done
  [ "$failed" -eq 0 ] && log "ok   node wrappers in devel/lib/teleimpedance run $VENV/bin/python"
  rpp="$(env -i HOME="${HOME:-/root}" PATH=/usr/bin:/bin bash -c \
    'set +u; source "$1/devel/setup.bash" >/dev/null 2>&1; printf %s "$ROS_PACKAGE_PATH"' _ "$ROOT")"
  found="$(env -i HOME="${HOME:-/root}" PATH=/usr/bin:/bin bash -c \
    'set +u; source "$1/devel/setup.bash" >/dev/null 2>&1; rospack find teleimpedance 2>/dev/null' _ "$ROOT")"
  if [ "$found" = "$ROOT/src/teleimpedance" ]; then
    log "ok   ROS_PACKAGE_PATH=$rpp finds teleimpedance"
  else
    log "FAIL ROS_PACKAGE_PATH='$rpp' does not find $ROOT/src/teleimpedance (is ros-environment installed?)"
    failed=1
  fi
  if command -v rviz >/dev/null 2>&1; then
    qt="$(ldd "$(command -v rviz)" 2>/dev/null | grep -o 'libQt[56]Core' | head -n1 | tr -dc 56)"
    plugin="$(ls /usr/lib/*/qt"${qt:-5}"/plugins/imageformats/libqsvg.so 2>/dev/null | head -n1)"
    if [ -n "$qt" ] && [ -n "$plugin" ]; then
      log "ok   rviz (Qt $qt) has the SVG image plugin $plugin"
    else
      log "FAIL rviz (Qt ${qt:-?}) has no SVG image plugin: its icons will not load (qt6-svg-plugins / libqt5svg5)"
      failed=1
    fi
  fi
  return "$failed"
}

usage() {
  cat <<'EOF'
usage: ./catkin_ws.sh COMMAND [ARGS...]

  setup              install what a fresh Debian 12 (bookworm) or 13 (trixie) lacks: Debian's
                     ROS 1 packages (as root, apt-get), the venv .venv, the pinned PyPI packages
  build              setup, then catkin_make with the venv's python
  setup-learn        the learning venv .venv-learn (robomimic, LeRobot, torch) from
                     requirements-learn.txt; run by test, so CI loads the datasets for real
  test [ARGS]        setup + setup-learn + build when needed, ruff, the whole pytest suite
                     (in a container or CI also installs openssh-server and iproute2 for the two-machine test)
  demo [ARGS]        the scripted, headless end-to-end demonstration (demo --help: its options)
  launch NAME [ARGS] roslaunch launch/NAME.launch (sim, real) with the workspace sourced;
                     launch NAME --ros-args lists its arguments; with operator_address:=A
                     robot_address:=B it points ROS_MASTER_URI and ROS_IP at A (unset ones)
  check              check the built workspace: the node wrappers run the venv's python, the
                     workspace is on ROS_PACKAGE_PATH, rviz can load its SVG icons
  shell              an interactive shell with the workspace sourced
  run CMD [ARGS]     run one command with the workspace sourced
  -h, --help         this text
EOF
}

main() {
  local cmd="${1:-}"
  [ $# -gt 0 ] && shift
  case "$cmd" in
    setup) cmd_setup ;;
    setup-learn) cmd_setup_learn ;;
    build) cmd_setup; cmd_build --force ;;
    test) cmd_test "$@" ;;
    demo) cmd_demo "$@" ;;
    launch) cmd_launch "$@" ;;
    check) cmd_check ;;
    shell) cmd_shell ;;
    run) cmd_run "$@" ;;
    -h|--help|help) usage ;;
    "") usage >&2; exit 2 ;;
    *) log "unknown command '$cmd' (./catkin_ws.sh --help lists the commands)"; exit 2 ;;
  esac
}

main "$@"
