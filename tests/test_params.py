"""The shared parameter readers: types checked once, every error naming prefix + key."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from teleimpedance.params import (
    REQUIRED,
    ParamError,
    ParamReader,
    dataclass_defaults,
    dataclass_from_params,
    params_from_defaults,
    require_positive,
)


@dataclass(frozen=True)
class _Settings:
    name: str = "m5"
    port: int = 11411
    rate: float = 100.0
    enabled: bool = True
    addresses: tuple[str, ...] = ()
    gains: tuple[float, ...] = (1.0, 2.0)

    def __post_init__(self) -> None:
        if not 1 <= self.port <= 65535:
            raise ValueError(f"port must be in 1..65535, got {self.port}")


def test_dataclass_from_params_converts_and_keeps_defaults():
    cfg = dataclass_from_params(
        _Settings,
        {"port": 5, "rate": 30, "addresses": ["10.0.0.2"], "gains": [3, 4.5], "other": "x"},
        "/node/",
    )
    assert cfg == _Settings(port=5, rate=30.0, addresses=("10.0.0.2",), gains=(3.0, 4.5))
    assert isinstance(cfg.rate, float)
    assert dataclass_from_params(_Settings, {"port": 7.0}).port == 7
    # roslaunch types value="0" as an int, and an empty YAML value is null: both are strings.
    assert dataclass_from_params(_Settings, {"name": 0}).name == "0"
    assert dataclass_from_params(_Settings, {"name": None}).name == ""


def test_params_from_defaults_checks_each_key_against_its_default():
    defaults = {"rate": 30.0, "frame_id": "camera", "shading": True, "seed": 0, "topics": []}
    got = params_from_defaults(defaults, {"rate": 15, "seed": 3, "topics": ["a"], "x": 1}, "/n/")
    assert got == {"rate": 15.0, "frame_id": "camera", "shading": True, "seed": 3, "topics": ["a"]}
    assert isinstance(got["rate"], float)
    assert defaults["rate"] == 30.0  # the defaults are not changed
    with pytest.raises(ParamError, match="/n/shading must be true or false"):
        params_from_defaults(defaults, {"shading": "false"}, "/n/")
    with pytest.raises(ParamError, match="/n/seed must be an integer"):
        params_from_defaults(defaults, {"seed": 0.5}, "/n/")
    assert dataclass_defaults(_Settings)["port"] == 11411


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"port": "80"}, "/node/port must be a number"),
        ({"port": 80.5}, "/node/port must be an integer"),
        ({"port": True}, "/node/port must be a number"),
        ({"enabled": "false"}, "/node/enabled must be true or false"),
        ({"name": [5]}, "/node/name must be a string"),
        ({"addresses": "10.0.0.2"}, "/node/addresses must be a list"),
        ({"addresses": [1]}, "/node/addresses must be a list of strings"),
        ({"gains": [1, "x"]}, "/node/gains must be a list of numbers"),
        ({"port": 70000}, "port must be in 1..65535"),
    ],
)
def test_dataclass_from_params_errors_name_the_key(params, message):
    with pytest.raises(ParamError, match=message):
        dataclass_from_params(_Settings, params, "/node/")


class _AreaError(ParamError):
    pass


def test_reader_reads_values_sections_and_ranges():
    read = ParamReader(_AreaError)
    d = {"a": 2, "b": {"c": 1.5}, "flag": False, "n": 3, "v": [1, 2, 3], "none": None}
    assert read.number(d, "a", "/x/", minimum=0.0, maximum=2.0) == 2.0
    assert read.number(d, "missing", "/x/", 0.5) == 0.5
    assert read.section(d, "b", "/x/") == {"c": 1.5}
    assert read.section(d, "none", "/x/") == {} and read.section(d, "gone", "/x/") == {}
    assert read.boolean(d, "flag", "/x/") is False
    assert read.integer(d, "n", "/x/", minimum=1, maximum=3) == 3
    np.testing.assert_array_equal(read.vector(d, "v", 3, "/x/", positive=True), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(read.vector(d, "a", 4, "/x/", broadcast=True), [2.0] * 4)
    assert read.value(d, "gone", "/x/", None) is None
    assert repr(REQUIRED) == "REQUIRED"


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda r, d: r.value(d, "gone", "/x/"), "missing parameter '/x/gone'"),
        (lambda r, d: r.section(d, "gone", "/x/", required=True), "missing parameter '/x/gone'"),
        (lambda r, d: r.section(d, "a", "/x/"), "'/x/a' must be a mapping"),
        (lambda r, d: r.number(d, "s", "/x/"), "'/x/s' must be a finite number"),
        (lambda r, d: r.number(d, "flag", "/x/"), "'/x/flag' must be a finite number"),
        (lambda r, d: r.number(d, "nan", "/x/"), "'/x/nan' must be a finite number"),
        (lambda r, d: r.number(d, "a", "/x/", minimum=3), r"'/x/a' must be in \[3, inf\]"),
        (lambda r, d: r.number(d, "a", "/x/", maximum=1), r"'/x/a' must be in \[-inf, 1\]"),
        (lambda r, d: r.integer(d, "flag", "/x/"), "'/x/flag' must be an integer"),
        (lambda r, d: r.integer(d, "f", "/x/"), "'/x/f' must be an integer"),
        (lambda r, d: r.integer(d, "a", "/x/", minimum=8), r"integer in \[8, inf\], got 2"),
        (lambda r, d: r.boolean(d, "s", "/x/"), "'/x/s' must be true or false"),
        (lambda r, d: r.vector(d, "v", 2, "/x/"), "'/x/v' must be 2 numbers"),
        (lambda r, d: r.vector(d, "s", 3, "/x/"), "'/x/s' must be 3 numbers"),
        (lambda r, d: r.vector(d, "a", 3, "/x/"), "'/x/a' must be 3 numbers"),
        (lambda r, d: r.vector(d, "vnan", 2, "/x/"), "'/x/vnan' must be finite"),
        (lambda r, d: r.vector(d, "vneg", 2, "/x/", positive=True), "'/x/vneg' must be > 0"),
        (lambda r, d: r.vector(d, "vneg", 2, "/x/", minimum=0.0), "'/x/vneg' must be >= 0.0"),
    ],
)
def test_reader_errors_are_the_areas_and_name_the_key(call, message):
    d = {
        "a": 2,
        "s": "abc",
        "flag": True,
        "nan": float("nan"),
        "f": 2.0,
        "v": [1, 2, 3],
        "vnan": [1.0, float("nan")],
        "vneg": [1.0, -1.0],
    }
    with pytest.raises(_AreaError, match=message):
        call(ParamReader(_AreaError), d)


def test_require_positive_names_the_first_bad_attribute():
    good = _Settings()
    require_positive(good, ("port", "rate"))
    with pytest.raises(_AreaError, match="rate must be > 0 Hz, got 0.0"):
        require_positive(_Settings(rate=0.0), ("port", "rate"), _AreaError, "Hz")
    with pytest.raises(ParamError, match="rate must be > 0, got nan"):
        require_positive(_Settings(rate=float("nan")), ("rate",))
