"""rosbags' deserializer for one message type, and whether a log's definition is the standard Imu layout.

The vectorised decoder (:mod:`imuprop.readers.imu_codec`) reads payloads by
the fixed layout of the standard ``sensor_msgs/Imu``; a log that defines the
type otherwise is decoded by rosbags, through the definitions it embeds or a
default type store.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable
from typing import Any

from imuprop.readers.imu_codec import Deserialize

DEFAULT_ROS2_STORE = "ROS2_HUMBLE"
DEFAULT_ROS1_STORE = "ROS1_NOETIC"


def _resolvable(types: Any, msgtype: str) -> bool:
    """Every message type ``msgtype`` refers to (itself included) is defined in ``types``.

    Checked on the parsed definitions, without compiling them (which costs tens of ms);
    the two types every store has (``builtin_interfaces`` Time and Duration) count as defined.
    """
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.base import Nodetype  # type: ignore[attr-defined]

    seen: set[str] = set(get_typestore(Stores.EMPTY).fielddefs)
    todo = [msgtype]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        if name not in types:
            return False
        seen.add(name)
        for _field, desc in types[name][1]:
            node, arg = desc
            while node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
                node, arg = arg[0]
            if node == Nodetype.NAME:
                todo.append(str(arg))
    return True


#: The fields (name, type) of sensor_msgs/Imu and the types it holds, as the fixed layout reads them.
_STANDARD_FIELDS = {
    "sensor_msgs/msg/Imu": (
        ("header", "std_msgs/msg/Header"),
        ("orientation", "geometry_msgs/msg/Quaternion"),
        ("orientation_covariance", "float64[9]"),
        ("angular_velocity", "geometry_msgs/msg/Vector3"),
        ("angular_velocity_covariance", "float64[9]"),
        ("linear_acceleration", "geometry_msgs/msg/Vector3"),
        ("linear_acceleration_covariance", "float64[9]"),
    ),
    "geometry_msgs/msg/Quaternion": (("x", "float64"), ("y", "float64"), ("z", "float64"), ("w", "float64")),
    "geometry_msgs/msg/Vector3": (("x", "float64"), ("y", "float64"), ("z", "float64")),
    "builtin_interfaces/msg/Time": (("sec", "int32"), ("nanosec", "uint32")),
}
#: std_msgs/Header per encoding (ROS 1's has a sequence number first).
_STANDARD_HEADER = {
    "cdr": (("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")),
    "ros1": (("seq", "uint32"), ("stamp", "builtin_interfaces/msg/Time"), ("frame_id", "string")),
}


def _type_name(desc: Any) -> str:
    """A parsed field type as text: ``float64``, ``string<=8``, ``pkg/msg/Name``, ``float64[9]``, ``uint8[]``."""
    from rosbags.typesys.base import Nodetype  # type: ignore[attr-defined]

    node, arg = desc
    if node == Nodetype.BASE:
        name, bound = arg
        return f"{name}<={bound}" if bound else str(name)
    if node == Nodetype.NAME:
        return str(arg)
    inner, size = arg
    return f"{_type_name(inner)}[{size if node == Nodetype.ARRAY else ''}]"


def _standard_imu(types: dict[str, Any], msgtype: str, encoding: str) -> bool:
    """Whether parsed definitions give ``msgtype`` exactly the layout of the standard ``sensor_msgs/Imu``.

    Field names count too: a definition that swaps two fields of one size would
    otherwise be read with the wrong values in them.
    """
    expected = {**_STANDARD_FIELDS, "std_msgs/msg/Header": _STANDARD_HEADER[encoding]}
    names = {"sensor_msgs/msg/Imu": msgtype}
    for canonical, fields in expected.items():
        name = names.get(canonical, canonical)
        if name not in types:
            if canonical == "builtin_interfaces/msg/Time":
                continue  # every type store has it
            return False
        if tuple((f, _type_name(d)) for f, d in types[name][1]) != fields:
            return False
    return True


def _idl_types(text: str, parse: Callable[[str], Any]) -> dict[str, Any]:
    """Types of an IDL definition as rosbag2 embeds it: one section per type, each parsed on its own.

    rosidl-generated IDL opens with ``//`` comments and ``#include`` lines, which
    rosbags' parser does not take; they carry nothing the layout needs.
    """
    types: dict[str, Any] = {}
    for section in re.split(r"^=+\n(?:IDL: .*\n)?", text, flags=re.MULTILINE):
        lines = section.splitlines()
        body = "\n".join(x for x in lines if not x.startswith("#include") and not x.lstrip().startswith("//"))
        if body.strip():
            types.update(parse(body))
    return types


class Deserializer:
    """rosbags' deserializer for one message type, built when first called.

    Building it (parsing the log's definitions, compiling the type, or loading
    a default type store) costs tens of milliseconds, and payloads that fit the
    fixed layout never need it.

    Args:
        msgtype: normalised type name (``pkg/msg/Name``).
        encoding: ``cdr`` or ``ros1``.
        definition: the definition text embedded in the log, if any.
        definition_format: ``msg`` or ``idl``.
        ros1: the default type store is ROS 1 Noetic rather than ROS 2 Humble.
        standard: ``False`` when the log itself says the type is not the standard
            one (a ROS 1 md5 sum that differs): the fixed layout is then never trusted.
    """

    def __init__(
        self,
        msgtype: str,
        encoding: str,
        definition: str = "",
        definition_format: str = "",
        *,
        ros1: bool = False,
        standard: bool = True,
    ) -> None:
        self.msgtype = msgtype
        self.encoding = encoding
        self._definition = definition
        self._format = definition_format
        self._default = DEFAULT_ROS1_STORE if ros1 else DEFAULT_ROS2_STORE
        self._types: dict[str, Any] | None = None
        self._parsed = False
        self._decode: Deserialize | None = None
        self._standard: bool | None = None if standard else False
        self._lock = threading.Lock()  # the sqlite3 reader decodes in several threads

    def _embedded(self) -> dict[str, Any] | None:
        """The log's definitions parsed (once), ``None`` when absent, unreadable or lacking the type."""
        with self._lock:
            return self._parse()

    def _parse(self) -> dict[str, Any] | None:
        """:meth:`_embedded` for a caller holding the lock."""
        if not self._parsed:
            self._parsed = True
            if self._definition:
                from rosbags.typesys import get_types_from_idl, get_types_from_msg

                try:
                    if self._format == "idl":
                        types = _idl_types(self._definition, get_types_from_idl)
                    else:
                        types = get_types_from_msg(self._definition, self.msgtype)
                except Exception:
                    types = None
                self._types = dict(types) if types and _resolvable(types, self.msgtype) else None
        return self._types

    def standard_layout(self) -> bool:
        """Whether the fixed layout may be trusted: no readable definition in the log, or the standard one."""
        if self._standard is None:
            types = self._embedded()
            self._standard = types is None or _standard_imu(types, self.msgtype, self.encoding)
        return self._standard

    @property
    def source(self) -> str:
        """``embedded`` (the log's own definitions) or the name of the default type store used."""
        return "embedded" if self._embedded() is not None else self._default

    def _build(self) -> Deserialize:
        from rosbags.typesys import Stores, get_typestore

        store = None
        types = self._parse()
        if types is not None:
            try:
                store = get_typestore(Stores.EMPTY)
                store.register(types)
                store.get_msgdef(self.msgtype)
            except Exception:
                store, self._types = None, None
        if store is None:
            store = get_typestore(getattr(Stores, self._default))
        msgtype = self.msgtype
        if self.encoding == "ros1":
            return lambda raw: store.deserialize_ros1(raw, msgtype)
        return lambda raw: store.deserialize_cdr(raw, msgtype)

    def __call__(self, raw: bytes) -> Any:
        """One payload decoded into rosbags' message object."""
        if self._decode is None:
            with self._lock:
                if self._decode is None:
                    self._decode = self._build()
        return self._decode(raw)


__all__ = ["DEFAULT_ROS1_STORE", "DEFAULT_ROS2_STORE", "Deserializer"]
