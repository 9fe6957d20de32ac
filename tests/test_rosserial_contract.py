"""The device contract (ROS-free): parsing, topic and type checks with name resolution, the
parameter namespace, field ranges; and the contract in config/m5_bridge.yaml survives the
parameter server (loaded through roslaunch)."""

from __future__ import annotations

import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml

from teleimpedance.rosserial.contract import (
    DEFAULT_CONTRACT,
    ContractError,
    DeviceContract,
    range_violation,
)

ROOT = Path(__file__).resolve().parents[1]


def resolve(name: str) -> str:  # the bridge in namespace /ns, named /ns/m5_bridge
    if name.startswith("/"):
        return name
    if name.startswith("~"):
        return "/ns/m5_bridge/" + name[1:].lstrip("/")
    return "/ns/" + name


def test_default_contract_allows_only_state_and_haptic():
    c = DeviceContract.from_mapping(DEFAULT_CONTRACT)
    state = "teleimpedance_msgs/InterfaceState"
    assert c.check_endpoint("publisher", "interface/state", state, resolve)[0] is not None
    assert c.check_endpoint("publisher", "/ns/interface/state", state, resolve)[0] is not None
    rule, why = c.check_endpoint("publisher", "interface/state", "std_msgs/String", resolve)
    assert rule is None and "must be teleimpedance_msgs/InterfaceState" in why
    for topic in ("/teleop/command", "/ns/teleop/command", "~interface/state", "/interface/state"):
        rule, why = c.check_endpoint("publisher", topic, state, resolve)
        assert rule is None and "outside the device contract" in why
    assert c.check_endpoint("subscriber", "interface/haptic", "std_msgs/Float32", resolve)[0]
    assert c.check_endpoint("subscriber", "robot/ee_pose", "geometry_msgs/PoseStamped", resolve)[1]
    assert c.check_endpoint("subscriber", "interface/state", state, resolve)[0] is None


def test_parameter_namespace():
    c = DeviceContract.from_mapping(DEFAULT_CONTRACT)
    ns = resolve(c.param_namespace)
    assert ns == "/ns/m5_bridge/device"
    assert c.param_name("gains", ns) == "/ns/m5_bridge/device/gains"
    assert c.param_name("~gains", ns) == "/ns/m5_bridge/device/gains"
    assert c.param_name("/ns/m5_bridge/device/a/b", ns) == "/ns/m5_bridge/device/a/b"
    for bad in ("/ns/secret", "/ns/m5_bridge/devicex", "../x", "a/../../x", "", "a b", "/"):
        assert c.param_name(bad, ns) is None, bad


def test_ranges():
    c = DeviceContract.from_mapping(DEFAULT_CONTRACT)
    rule = c.publish[0]
    ok = SimpleNamespace(fsr_translational=4095, fsr_rotational=0, scaling=1.0)
    assert range_violation(ok, rule) is None
    assert "65279" in range_violation(
        SimpleNamespace(**{**ok.__dict__, "fsr_rotational": 65279}), rule
    )
    assert range_violation(SimpleNamespace(**{**ok.__dict__, "scaling": float("nan")}), rule)


@pytest.mark.parametrize(
    "data, match",
    [
        ({"publish": {"interface/state": {"type": "a/B"}}}, "must be a list"),
        ({"publish": [{"type": "a/B"}]}, "topic must be a non-empty string"),
        ({"publish": [{"topic": "x", "type": "nopkg"}]}, "not of the form pkg/Type"),
        ({"publish": [{"topic": "x", "type": "a/B", "ranges": {"f": [2, 1]}}]}, "min, max"),
        ({"subscribe": [{"topic": "x", "type": "a/B", "ranges": {}}]}, "unknown keys"),
        ({"publsh": []}, "unknown keys"),
    ],
)
def test_malformed_contracts_name_the_key(data, match):
    with pytest.raises(ContractError, match=match):
        DeviceContract.from_mapping(data, "/m5_bridge/contract")


def test_yaml_contract_survives_the_parameter_server():
    launch = ROOT / "src" / "teleimpedance" / "launch" / "m5_bridge.launch"
    out = subprocess.run(
        ["roslaunch", "--dump-params", str(launch)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    params = yaml.safe_load(out.stdout)
    prefix = "/m5_bridge/contract/"
    loaded = {k[len(prefix) :]: v for k, v in params.items() if k.startswith(prefix)}
    assert set(loaded) == {"publish", "subscribe", "param_namespace"}, loaded
    contract = DeviceContract.from_mapping(loaded)
    assert contract == DeviceContract.from_mapping(DEFAULT_CONTRACT)
