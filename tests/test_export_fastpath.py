"""Export fast paths: images read in place from raw bytes, npz members streamed into the zip."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from teleimpedance.export.core import ConvertError, Demo, _image, _image_raw
from teleimpedance.export.writers import write_npz


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC)


def _image_msg(store, data: np.ndarray, h: int, w: int, step: int, enc: str, frame: str):
    t = store.types
    stamp = t["builtin_interfaces/msg/Time"](sec=12, nanosec=34)
    header = t["std_msgs/msg/Header"](seq=7, stamp=stamp, frame_id=frame)
    return t["sensor_msgs/msg/Image"](
        header=header, height=h, width=w, encoding=enc, is_bigendian=0, step=step, data=data
    )


@pytest.mark.parametrize(
    ("enc", "ch", "pad", "frame"),
    [("rgb8", 3, 0, "camera"), ("bgr8", 3, 5, ""), ("mono8", 1, 3, "wrist_camera_optical"),
     ("rgba8", 4, 0, "x"), ("bgra8", 4, 2, "static")],
)  # fmt: skip
def test_raw_image_equals_the_deserialised_one(enc: str, ch: int, pad: int, frame: str) -> None:
    store = _store()
    h, w = 5, 7
    step = w * ch + pad
    data = np.arange(h * step, dtype=np.uint32).astype(np.uint8)
    raw = store.serialize_ros1(
        _image_msg(store, data, h, w, step, enc, frame), "sensor_msgs/msg/Image"
    )
    fast = _image_raw(raw, "b.bag")
    pixels = data.reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    expected = {
        "rgb8": pixels, "bgr8": pixels[:, :, ::-1], "mono8": np.repeat(pixels, 3, axis=2),
        "rgba8": pixels[:, :, :3], "bgra8": pixels[:, :, 2::-1],
    }[enc]  # fmt: skip
    assert fast.shape == (h, w, 3)
    np.testing.assert_array_equal(fast, expected)
    np.testing.assert_array_equal(
        fast, _image(store.deserialize_ros1(raw, "sensor_msgs/msg/Image"), "b")
    )
    if enc == "rgb8":  # a view of the message bytes: no copy before the output array
        assert np.shares_memory(fast, np.frombuffer(raw, np.uint8))


def test_raw_image_truncated_or_unsupported_is_a_clear_error() -> None:
    store = _store()
    data = np.zeros(4 * 4 * 3, np.uint8)
    raw = store.serialize_ros1(
        _image_msg(store, data, 4, 4, 12, "rgb8", "c"), "sensor_msgs/msg/Image"
    )
    with pytest.raises(ConvertError, match="b.bag: a sensor_msgs/Image message is truncated"):
        _image_raw(raw[:-1], "b.bag")
    with pytest.raises(ConvertError, match="truncated"):
        _image_raw(raw[:20], "b.bag")
    raw16 = store.serialize_ros1(
        _image_msg(store, data, 4, 2, 12, "16UC1", "c"), "sensor_msgs/msg/Image"
    )
    with pytest.raises(ConvertError, match="encoding '16UC1' is not supported"):
        _image_raw(raw16, "b.bag")


def test_streamed_npz_has_the_members_and_bytes_of_np_savez(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    arrays = {
        "time": np.arange(5, dtype=np.int64) * 33_333_333,
        "obs/ee_pos": rng.normal(size=(5, 3)),
        "obs/images/static": rng.integers(0, 255, (5, 6, 8, 3), dtype=np.uint8),
        "obs/ee_quat": rng.normal(size=(5, 8))[:, ::2],  # not contiguous
        "task/success": np.array([False, False, True, True, True]),
        "interface/fsr": np.arange(10, dtype=np.uint16).reshape(5, 2),
        "empty": np.zeros((0, 3)),
        "success": np.array(True),
    }
    demo = Demo("d", Path("d.bag"), arrays, {"task": "peg", "n": 1})
    path = write_npz(demo, tmp_path)
    assert path == tmp_path / "d.npz"
    assert not list(tmp_path.glob(".*part"))
    ref = tmp_path / "ref.npz"
    np.savez(ref, **arrays, __meta__=np.array(json.dumps({"task": "peg", "n": 1})))
    with zipfile.ZipFile(path) as ours, zipfile.ZipFile(ref) as theirs:
        assert ours.namelist() == theirs.namelist()
        assert all(i.compress_type == zipfile.ZIP_STORED for i in ours.infolist())
        for name in theirs.namelist():  # identical npy bytes (header and data); CRCs checked
            assert ours.read(name) == theirs.read(name), name
    with np.load(path) as z:
        for key, value in arrays.items():
            assert z[key].shape == value.shape and z[key].dtype == value.dtype
            np.testing.assert_array_equal(z[key], value)
        assert json.loads(str(z["__meta__"])) == {"task": "peg", "n": 1}


def test_one_process_with_the_writer_thread_keeps_order_and_reports_failures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """--jobs 1: demo i is written while i + 1 converts; a failed write is that bag's error."""
    from teleimpedance.export import cli, synth

    bags = tmp_path / "bags"
    bags.mkdir()
    stamps = {}
    for name in ("a", "b", "d", "e"):
        stamps[name] = synth.write_bag(
            bags / f"{name}.bag", 0.5, synth.default_streams(100.0), image_size=(16, 12)
        )
    (bags / "c.bag").write_bytes(b"")  # fails to convert while a's write may be pending
    real = cli.write_npz

    def failing(demo, out_dir, compress=False):
        if demo.name == "d":
            raise OSError(28, "No space left on device")
        return real(demo, out_dir, compress=compress)

    monkeypatch.setattr(cli, "write_npz", failing)
    assert cli.main([str(bags), "-o", str(tmp_path / "out"), "--no-progress", "-q"]) == 1
    errors = [x for x in capsys.readouterr().err.splitlines() if x.startswith("error:")]
    assert len(errors) == 2
    assert "c.bag" in errors[0] and "empty file" in errors[0]
    assert "d.bag: writing its demonstration failed" in errors[1] and "No space" in errors[1]
    index = json.loads((tmp_path / "out" / "index.json").read_text())
    assert [d["name"] for d in index["demos"]] == ["a", "b", "e"]
    assert [Path(f["source_bag"]).name for f in index["failed"]] == ["c.bag", "d.bag"]
    for name in ("a", "b", "e"):
        with np.load(tmp_path / "out" / f"{name}.npz") as z:
            img = z["obs/images/static"]
            assert img.shape[1:] == (12, 16, 3)
            t = z["time"]
            cam = stamps[name]["/robot/static_camera/image_raw"]
            k = np.searchsorted(cam, t, side="right") - 1  # the held frame of each sample
            for i in range(len(t)):
                np.testing.assert_array_equal(img[i], synth.image(int(k[i]), 16, 12))
    assert not (tmp_path / "out" / "d.npz").exists()


@pytest.mark.parametrize("fmt", ["npz", "hdf5"])
def test_export_image_downscale_keeps_every_nth_pixel(tmp_path: Path, fmt: str) -> None:
    from teleimpedance.export import cli, synth

    bags = tmp_path / "bags"
    bags.mkdir()
    stamps = synth.write_bag(bags / "a.bag", 0.5, synth.default_streams(100.0), image_size=(16, 12))
    out = tmp_path / "out"
    args = [str(bags), "-o", str(out), "--no-progress", "-q", "--format", fmt]
    assert cli.main([*args, "--image-downscale", "0"]) == 2
    assert cli.main([*args, "--image-downscale", "3"]) == 0
    index = json.loads((out / "index.json").read_text())
    assert index["settings"]["image_downscale"] == 3
    if fmt == "npz":
        with np.load(out / "a.npz") as z:
            t, img = z["time"], z["obs/images/wrist"]
            meta = json.loads(str(z["__meta__"]))
        assert meta["export_image_downscale"] == 3
    else:
        import h5py

        with h5py.File(out / "dataset.hdf5", "r") as f:
            t, img = f["data/demo_0/time"][()], f["data/demo_0/obs/wrist_image"][()]
    assert img.shape == (len(t), 4, 6, 3)  # rows 0 3 6 9 of 12, columns 0 3 ... 15 of 16
    cam = stamps["/robot/wrist_camera/image_raw"]
    k = np.searchsorted(cam, t, side="right") - 1
    for i in range(len(t)):
        np.testing.assert_array_equal(img[i], synth.image(int(k[i]), 16, 12)[::3, ::3])


def test_hdf5_from_one_process_equals_the_merged_parts(tmp_path: Path) -> None:
    """--jobs 1 writes demos straight into dataset.hdf5; --jobs 2 merges part files: same file."""
    import h5py

    from teleimpedance.export import cli, synth

    bags = tmp_path / "bags"
    bags.mkdir()
    for i, name in enumerate(("a", "c", "d")):
        synth.write_bag(
            bags / f"{name}.bag",
            0.4 + 0.1 * i,
            synth.default_streams(100.0),
            t0_ns=synth.T0_NS + i * 10**9,
            image_size=(16, 12),
            metadata={"success": name != "c"},
        )
    (bags / "b.bag").write_bytes(b"not a bag")
    outs = {}
    for jobs in ("1", "2"):
        outs[jobs] = tmp_path / f"j{jobs}"
        args = [str(bags), "-o", str(outs[jobs]), "--no-progress", "-q", "--format", "hdf5"]
        assert cli.main([*args, "--jobs", jobs, "--valid-fraction", "0.34"]) == 1  # b failed
        assert sorted(p.name for p in outs[jobs].iterdir()) == ["dataset.hdf5", "index.json"]

    def content(path: Path) -> dict:
        items: dict = {}
        with h5py.File(path, "r") as f:

            def visit(name: str, obj) -> None:
                attrs = {k: v for k, v in obj.attrs.items() if k != "date"}
                if isinstance(obj, h5py.Dataset):
                    items[name] = (obj[()], obj.chunks, attrs)
                else:
                    items[name] = (None, None, attrs)

            f.visititems(visit)
            items["/"] = (None, None, {k: v for k, v in f["data"].attrs.items() if k != "date"})
        return items

    one, two = content(outs["1"] / "dataset.hdf5"), content(outs["2"] / "dataset.hdf5")
    assert one.keys() == two.keys()
    assert {k for k in one if k.count("/") == 1 and k.startswith("data/")} == {
        "data/demo_0", "data/demo_1", "data/demo_2"
    }  # fmt: skip
    for key in one:
        a, b = one[key], two[key]
        if a[0] is None:
            assert b[0] is None, key
        else:
            np.testing.assert_array_equal(a[0], b[0], err_msg=key)
        assert a[1] == b[1], key  # images chunked one frame per chunk in both
        assert a[2].keys() == b[2].keys(), key
        for k in a[2]:
            np.testing.assert_array_equal(a[2][k], b[2][k], err_msg=f"{key} {k}")
    assert one["data/demo_1/obs/static_image"][1] == (1, 12, 16, 3)
    assert [x.decode() for x in one["mask/valid"][0]] == [x.decode() for x in two["mask/valid"][0]]
    index = json.loads((outs["1"] / "index.json").read_text())
    assert [d["file"] for d in index["demos"]] == [
        "dataset.hdf5:data/demo_0", "dataset.hdf5:data/demo_1", "dataset.hdf5:data/demo_2"
    ]  # fmt: skip
    assert [Path(f["source_bag"]).name for f in index["failed"]] == ["b.bag"]
