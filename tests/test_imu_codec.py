"""The vectorised sensor_msgs/Imu codec against rosbags' own serializer and deserializer."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, TypedDict

import numpy as np
import pytest
from conftest import as_imu_message
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore

from imuprop.readers.batches import RawBatch, compact, decode_batches
from imuprop.readers.definitions import Deserializer
from imuprop.readers.imu_codec import ImuArrays, decode_imu, gather_rows, valid_orientation
from imuprop.simulate.bag import encode_imu

if TYPE_CHECKING:
    from conftest import ImuMessage
    from rosbags.typesys.store import MsgType, Typestore

IMU = "sensor_msgs/msg/Imu"
ROS2 = get_typestore(Stores.ROS2_HUMBLE)
ROS1 = get_typestore(Stores.ROS1_NOETIC)


def _message(store: Typestore, i: int, frame_id: str, rng: np.random.Generator) -> ImuMessage:
    t = store.types
    stamp = t["builtin_interfaces/msg/Time"](sec=int(1_600_000_000 + i), nanosec=int(i * 7919 % 10**9))
    header_kw: dict[str, MsgType | int] = {"stamp": stamp}
    if store is ROS1:
        header_kw["seq"] = i
    vec = t["geometry_msgs/msg/Vector3"]
    q = rng.normal(size=4)
    msg = t[IMU](
        header=t["std_msgs/msg/Header"](frame_id=frame_id, **header_kw),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        orientation_covariance=rng.normal(size=9),
        angular_velocity=vec(*rng.normal(size=3) * 10),
        angular_velocity_covariance=rng.normal(size=9),
        linear_acceleration=vec(*rng.normal(size=3)),
        linear_acceleration_covariance=rng.normal(size=9),
    )
    return as_imu_message(msg)


def _payloads(encoding: str, frame_ids: list[str], seed: int = 0) -> tuple[list[bytes], list[ImuMessage]]:
    rng = np.random.default_rng(seed)
    store = ROS1 if encoding == "ros1" else ROS2
    msgs = [_message(store, i, f, rng) for i, f in enumerate(frame_ids)]
    if encoding == "ros1":
        raw = [bytes(ROS1.serialize_ros1(m, IMU)) for m in msgs]
    else:
        raw = [bytes(ROS2.serialize_cdr(m, IMU, little_endian=encoding == "cdr_le")) for m in msgs]
    return raw, msgs


def _deserializer(encoding: str) -> Callable[[bytes], object]:
    if encoding == "ros1":
        return lambda b: ROS1.deserialize_ros1(b, IMU)
    return lambda b: ROS2.deserialize_cdr(b, IMU)


class Expected(TypedDict):
    """The fields rosbags' deserializer finds in each payload, one row per payload."""

    stamp_ns: NDArray[np.int64]
    quat_wxyz: NDArray[np.float64]
    omega: NDArray[np.float64]
    accel: NDArray[np.float64]
    orientation_cov0: NDArray[np.float64]
    frames: list[str]


def _expected(raw: list[bytes], encoding: str) -> Expected:
    des = _deserializer(encoding)
    msgs = [as_imu_message(des(b)) for b in raw]
    return {
        "stamp_ns": np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs], np.int64),
        "quat_wxyz": np.array([[m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z] for m in msgs]),
        "omega": np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in msgs]),
        "accel": np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in msgs]),
        "orientation_cov0": np.array([m.orientation_covariance[0] for m in msgs]),
        "frames": [m.header.frame_id for m in msgs],
    }


def _decode(raw: list[bytes], encoding: str, **kw: bool) -> ImuArrays:
    lengths = np.array([len(b) for b in raw], np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    enc = "ros1" if encoding == "ros1" else "cdr"
    return decode_imu(b"".join(raw), starts, lengths, enc, _deserializer(encoding), **kw)


def _assert_equal(out: ImuArrays, exp: Expected) -> None:
    for key in ("stamp_ns", "quat_wxyz", "omega", "accel", "orientation_cov0"):
        got = getattr(out, key)
        assert got.dtype == exp[key].dtype
        # Bit for bit: compare the bytes, so that -0.0 and NaN payloads count too.
        assert got.tobytes() == np.ascontiguousarray(exp[key]).tobytes(), key
    assert [out.frame_ids[k] for k in out.frame_index] == exp["frames"]


FRAMES = ["", "i", "im", "imu", "imu_", "imu_l", "imu_li", "imu_lin", "imu_link", "base_link/imu_0123", "é"]


@pytest.mark.parametrize("encoding", ["cdr_le", "cdr_be", "ros1"])
def test_mixed_frame_id_lengths_decode_exactly_as_rosbags(encoding: str) -> None:
    raw, _ = _payloads(encoding, FRAMES * 3)
    out = _decode(raw, encoding)
    assert out.slow == 0, "every standard payload takes the vectorised path"
    assert out.failed.size == 0
    assert np.array_equal(out.index, np.arange(len(raw)))
    _assert_equal(out, _expected(raw, encoding))
    assert out.frame_ids == FRAMES  # first-appearance order


@pytest.mark.parametrize("encoding", ["cdr_le", "cdr_be", "ros1"])
def test_payloads_off_the_layout_go_to_the_deserializer(encoding: str) -> None:
    raw, _ = _payloads(encoding, ["imu"] * 6)
    if encoding == "ros1":
        # Any change of length breaks ROS 1's exact size: the deserializer refuses it too.
        raw[2] = raw[2] + b"\0"
        out = _decode(raw, encoding)
        assert out.failed.tolist() == [2]
        assert "size mismatch" in out.failed_reasons[0]
        keep = [b for i, b in enumerate(raw) if i != 2]
        _assert_equal(out, _expected(keep, encoding))
    else:
        # CDR may carry up to 3 bytes of trailing padding; rosbags accepts it.
        raw[2] = raw[2] + b"\0\0"
        out = _decode(raw, encoding)
        assert out.slow == 1
        assert out.failed.size == 0
        _assert_equal(out, _expected(raw, encoding))


def test_unknown_encapsulation_is_not_guessed() -> None:
    raw, _ = _payloads("cdr_le", ["imu"] * 3)
    raw[1] = b"\x00\x03" + raw[1][2:]  # PL_CDR_LE: not the plain layout
    out = _decode(raw, "cdr_le")
    assert out.index.tolist() == [0, 2]
    assert out.failed.tolist() == [1]
    assert "encapsulation" in out.failed_reasons[0]


def test_trust_layout_false_uses_only_the_deserializer() -> None:
    raw, _ = _payloads("ros1", FRAMES)
    out = _decode(raw, "ros1", trust_layout=False)
    assert out.slow == len(raw)
    _assert_equal(out, _expected(raw, "ros1"))


def test_without_a_deserializer_misfits_are_reported_not_dropped() -> None:
    raw, _ = _payloads("cdr_le", ["imu"] * 3)
    raw[0] = raw[0][:-8]
    lengths = np.array([len(b) for b in raw])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    out = decode_imu(b"".join(raw), starts, lengths, "cdr", None)
    assert out.index.tolist() == [1, 2]
    assert out.failed.tolist() == [0]


@pytest.mark.parametrize("encoding", ["cdr_le", "cdr_be", "ros1"])
def test_encoder_writes_what_rosbags_serializes(encoding: str) -> None:
    raw, msgs = _payloads(encoding, FRAMES)
    stamp = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs], np.int64)
    tail = np.array(
        [
            [
                *(m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w),
                *m.orientation_covariance,
                *(m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z),
                *m.angular_velocity_covariance,
                *(m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z),
                *m.linear_acceleration_covariance,
            ]
            for m in msgs
        ]
    )
    enc = "ros1" if encoding == "ros1" else "cdr"
    ours = list(encode_imu(stamp, tail, FRAMES, enc, big_endian=encoding == "cdr_be"))
    assert ours == raw


def test_batches_are_compacted_and_grouped_without_changing_a_row() -> None:
    raw, _ = _payloads("cdr_le", FRAMES * 2)
    filler = b"\xee" * 1000  # another topic's bytes between the payloads
    buf = b""
    starts, lengths = [], []
    for b in raw:
        buf += filler
        starts.append(len(buf))
        lengths.append(len(b))
        buf += b
    whole = RawBatch(
        np.frombuffer(buf, np.uint8),
        np.array(starts, np.int64),
        np.array(lengths, np.int64),
        np.arange(len(raw), dtype=np.int64) * 10,
    )
    small = compact(whole)
    assert small.buf.size == sum(lengths)
    assert [small.payload(i) for i in range(len(raw))] == raw
    split = [
        RawBatch(whole.buf, whole.starts[a:b], whole.lengths[a:b], whole.log_ns[a:b]) for a, b in ((0, 5), (5, 22))
    ]
    out, log_ns, failed = decode_batches(split, "cdr", _deserializer("cdr_le"))
    _assert_equal(out, _expected(raw, "cdr_le"))
    assert log_ns.tolist() == list(range(0, 10 * len(raw), 10))
    assert failed.size == 0


@settings(max_examples=40, deadline=None)
@given(
    frames=st.lists(st.text(max_size=12), min_size=1, max_size=8),
    big=st.booleans(),
    stamp=st.integers(min_value=-(2**31) * 10**9, max_value=(2**31 - 1) * 10**9),
    values=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=37, max_size=37),
)
def test_any_frame_id_and_values_round_trip_bit_for_bit(
    frames: list[str], big: bool, stamp: int, values: list[float]
) -> None:
    stamps = np.full(len(frames), stamp, np.int64)
    tail = np.tile(np.array(values, np.float64), (len(frames), 1))
    raw = list(encode_imu(stamps, tail, frames, "cdr", big_endian=big))
    out = _decode(raw, "cdr_be" if big else "cdr_le")
    assert out.slow == 0
    _assert_equal(out, _expected(raw, "cdr_le"))


def test_valid_orientation_rules() -> None:
    q = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],  # valid
            [0.0, 0.0, 0.0, 0.0],  # all zeros: the phidgets driver's "none"
            [0.5, 0.5, 0.5, 0.5],  # valid, covariance[0] = -1 says "no orientation"
            [0.5, 0.5, 0.5, 0.6],  # not unit
            [np.nan, 0.0, 0.0, 1.0],  # not finite
            [0.7071, 0.7071, 0.0, 0.0],  # unit within 1e-3
        ]
    )
    cov0 = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.01])
    n = len(q)
    arrays = ImuArrays(np.arange(n), np.arange(n), np.column_stack([q, cov0, np.zeros((n, 6))]), np.zeros(n, np.int32))
    assert valid_orientation(arrays).tolist() == [True, False, False, False, False, True]


@settings(max_examples=60, deadline=None)
@given(
    size=st.integers(min_value=1, max_value=400),
    width=st.integers(min_value=1, max_value=40),
    first=st.integers(min_value=0, max_value=50),
    step=st.integers(min_value=0, max_value=60),
    count=st.integers(min_value=1, max_value=12),
    shuffle=st.booleans(),
)
def test_gather_rows_equals_slicing_each_row(
    *, size: int, width: int, first: int, step: int, count: int, shuffle: bool
) -> None:
    # Evenly spaced offsets take the strided view, any others the copy: both must equal plain slicing.
    buf = np.random.default_rng(size).integers(0, 256, size, dtype=np.uint8)
    pos = first + step * np.arange(count, dtype=np.int64)
    if shuffle:
        pos = np.random.default_rng(count).permutation(pos)
    pos = pos[pos + width <= size]
    rows = gather_rows(buf, pos, width)
    assert rows.shape == (pos.size, width)
    assert [r.tobytes() for r in rows] == [buf[p : p + width].tobytes() for p in pos.tolist()]


def test_deserializer_names_its_source_and_falls_back_from_a_bad_definition() -> None:
    msg = _message(ROS2, 3, "imu", np.random.default_rng(0))
    raw = bytes(ROS2.serialize_cdr(msg, IMU))
    definition = ROS2.generate_msgdef(IMU)[0]
    good = Deserializer(IMU, "cdr", definition, "msg")
    assert good.source == "embedded"
    assert good(raw).angular_velocity.x == msg.angular_velocity.x
    bad = Deserializer(IMU, "cdr", "this is not a message definition ][", "msg")
    assert bad.source == "ROS2_HUMBLE"
    assert bad(raw).header.stamp.nanosec == msg.header.stamp.nanosec
    assert Deserializer(IMU, "cdr").source == "ROS2_HUMBLE"
    assert Deserializer(IMU, "ros1", ros1=True).source == "ROS1_NOETIC"


_SWAPPED = """std_msgs/Header header
geometry_msgs/Quaternion orientation
float64[9] orientation_covariance
geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance
geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance
"""


_STANDARD_ORDER = [
    "std_msgs/Header header",
    "geometry_msgs/Quaternion orientation",
    "float64[9] orientation_covariance",
    "geometry_msgs/Vector3 angular_velocity",
    "float64[9] angular_velocity_covariance",
    "geometry_msgs/Vector3 linear_acceleration",
    "float64[9] linear_acceleration_covariance",
]


def _custom_store(definition: str) -> Typestore:
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    store.register({k: v for k, v in ROS2.fielddefs.items() if k != IMU})
    store.register(get_types_from_msg(definition, IMU))
    return store


def test_standard_layout_is_trusted_only_for_the_standard_definition() -> None:
    humble = ROS2.generate_msgdef(IMU)[0]
    noetic = ROS1.generate_msgdef(IMU, ros_version=1)[0]
    assert Deserializer(IMU, "cdr", humble, "msg").standard_layout()
    assert Deserializer(IMU, "ros1", noetic, "msg", ros1=True).standard_layout()
    assert Deserializer(IMU, "cdr").standard_layout()  # no definition: the default store's, the standard one
    swapped = _custom_store(_SWAPPED).generate_msgdef(IMU)[0]
    assert not Deserializer(IMU, "cdr", swapped, "msg").standard_layout()
    in_order = "\n".join(sorted(_SWAPPED.splitlines(), key=_STANDARD_ORDER.index))
    assert Deserializer(IMU, "cdr", _custom_store(in_order).generate_msgdef(IMU)[0], "msg").standard_layout()
    narrow = _custom_store(in_order.replace("float64[9] angular_velocity_cov", "float32[9] angular_velocity_cov"))
    assert not Deserializer(IMU, "cdr", narrow.generate_msgdef(IMU)[0], "msg").standard_layout()
    # A ROS 1 header in a CDR log is not the layout either.
    assert not Deserializer(IMU, "cdr", noetic, "msg").standard_layout()


def test_a_definition_with_swapped_fields_is_decoded_by_its_own_definition() -> None:
    # Same byte size as the standard Imu, angular velocity and acceleration swapped: the fixed
    # layout would read the accelerations as rates. Every payload goes to the deserializer instead.
    store = _custom_store(_SWAPPED)
    rng = np.random.default_rng(4)
    t = store.types
    raw = []
    for i in range(20):
        w, a = rng.normal(size=3), rng.normal(size=3)
        msg = t[IMU](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=i, nanosec=7), frame_id="imu"),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9),
            linear_acceleration=t["geometry_msgs/msg/Vector3"](x=a[0], y=a[1], z=a[2]),
            linear_acceleration_covariance=np.zeros(9),
            angular_velocity=t["geometry_msgs/msg/Vector3"](x=w[0], y=w[1], z=w[2]),
            angular_velocity_covariance=np.zeros(9),
        )
        raw.append(bytes(store.serialize_cdr(msg, IMU)))
    des = Deserializer(IMU, "cdr", store.generate_msgdef(IMU)[0], "msg")
    lengths = np.array([len(r) for r in raw])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    batch = RawBatch(np.frombuffer(b"".join(raw), np.uint8), starts, lengths, np.arange(20, dtype=np.int64))
    out, _, failed = decode_batches([batch], "cdr", des)
    expected = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in map(des, raw)])
    assert failed.size == 0
    assert out.slow == 20
    assert out.omega.tobytes() == expected.tobytes()
    assert np.array_equal(out.stamp_ns, np.arange(20) * 1_000_000_000 + 7)


@pytest.mark.parametrize("compression", ["bz2", "lz4", "zstd"])
def test_a_chunk_expanding_past_its_header_is_refused_without_expanding_it(compression: str) -> None:
    import bz2

    import lz4.frame  # type: ignore[import-untyped]
    import zstandard

    from imuprop.readers.storage import MAX_CHUNK_BYTES, decompress

    zeros = bytes(50_000_000)  # 50 MB of zeros: a few kB compressed
    packed = {
        "bz2": bz2.compress(zeros),
        "lz4": lz4.frame.compress(zeros),
        "zstd": zstandard.ZstdCompressor().compress(zeros),
    }[compression]
    assert len(packed) < 300_000
    with pytest.raises(ValueError, match=r"expands to more than 100 bytes, its header says 100"):
        decompress(compression, packed, 100)
    with pytest.raises(ValueError, match=r"more than the \d+ a chunk may"):
        decompress(compression, packed, MAX_CHUNK_BYTES + 1)
    assert decompress(compression, packed, len(zeros)) == zeros


@pytest.mark.parametrize("compression", ["bz2", "lz4", "zstd"])
def test_a_cut_chunk_expands_to_at_most_the_cap(compression: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import bz2

    import lz4.frame
    import zstandard

    from imuprop.readers import storage as imu_codec

    data = np.random.default_rng(0).integers(0, 4, 8_000_000, dtype=np.uint8).tobytes()
    packed = {
        "bz2": bz2.compress(data),
        "lz4": lz4.frame.compress(data),
        "zstd": zstandard.ZstdCompressor().compress(data),
    }[compression]
    cut = packed[: len(packed) * 3 // 4]
    monkeypatch.setattr(imu_codec, "MAX_CHUNK_BYTES", 1 << 20)
    out = imu_codec.decompress_prefix(compression, cut, 2**40)  # a header claiming a terabyte
    assert 0 < len(out) <= 1 << 20
    assert data.startswith(bytes(out))


def test_bz2_data_of_several_streams_expands_through_all_of_them() -> None:
    import bz2

    from imuprop.readers.storage import decompress, decompress_prefix

    rng = np.random.default_rng(1)
    a, b = rng.integers(0, 8, 60_000, dtype=np.uint8).tobytes(), rng.integers(0, 8, 50_000, dtype=np.uint8).tobytes()
    packed = bz2.compress(a) + bz2.compress(b)  # what rosbags' reader and bz2.decompress accept
    assert decompress("bz2", packed, len(a) + len(b)) == a + b
    assert decompress_prefix("bz2", packed, 1 << 20) == a + b
    assert decompress_prefix("bz2", packed[: len(bz2.compress(a)) + 10], 1 << 20) == a  # cut in the second


def _rosidl(types: dict[str, list[tuple[str, str]]]) -> str:
    """IDL as rosidl generates it and rosbag2 embeds it: a section per type, with comments and includes."""
    sections = []
    for name, fields in types.items():
        pkg, _, leaf = name.split("/")
        members = "\n".join(f"      {kind} {field};" for kind, field in fields)
        sections.append(
            "=" * 80 + f"\nIDL: {name}\n// generated from rosidl_adapter/resource/msg.idl.em\n"
            f'#include "builtin_interfaces/msg/Time.idl"\n\nmodule {pkg} {{\n  module msg {{\n'
            f"    typedef double double__9[9];\n    struct {leaf} {{\n{members}\n    }};\n  }};\n}};\n"
        )
    return "".join(sections)


def _idl_imu(order: list[str]) -> str:
    imu_fields = {
        "header": "std_msgs::msg::Header",
        "orientation": "geometry_msgs::msg::Quaternion",
        "orientation_covariance": "double__9",
        "angular_velocity": "geometry_msgs::msg::Vector3",
        "angular_velocity_covariance": "double__9",
        "linear_acceleration": "geometry_msgs::msg::Vector3",
        "linear_acceleration_covariance": "double__9",
    }
    return _rosidl(
        {
            IMU: [(imu_fields[f], f) for f in order],
            "std_msgs/msg/Header": [("builtin_interfaces::msg::Time", "stamp"), ("string", "frame_id")],
            "geometry_msgs/msg/Quaternion": [("double", c) for c in "xyzw"],
            "geometry_msgs/msg/Vector3": [("double", c) for c in "xyz"],
            "builtin_interfaces/msg/Time": [("int32", "sec"), ("uint32", "nanosec")],
        }
    )


def test_rosidl_definitions_are_read_and_checked_like_msg_ones() -> None:
    # rosbags' IDL parser takes no comments or includes: the sections are parsed without them, so an
    # IDL schema is the log's own definition (a standard one keeps the fast layout, a swapped one not).
    names = [line.split()[1] for line in _STANDARD_ORDER]
    standard = Deserializer(IMU, "cdr", _idl_imu(names), "idl")
    assert standard.source == "embedded"
    assert standard.standard_layout()
    swapped = names.copy()
    swapped[3], swapped[5] = swapped[5], swapped[3]
    custom = Deserializer(IMU, "cdr", _idl_imu(swapped), "idl")
    assert custom.source == "embedded"
    assert not custom.standard_layout()
    msg = _message(ROS2, 2, "imu", np.random.default_rng(3))
    raw = bytes(ROS2.serialize_cdr(msg, IMU))
    # Decoded by the swapped definition, the standard message's acceleration lands in angular_velocity.
    assert custom(raw).angular_velocity.x == msg.linear_acceleration.x
    assert standard(raw).angular_velocity.x == msg.angular_velocity.x
