#!/usr/bin/env python3
"""Check that an MCAP file is a ROS 2 bag that third-party readers open and decode (method §6).

Usage:
    python3 tests/interop/bag_check.py BAG [--expect TOPIC=COUNT ...]
        [--check 'TOPIC[INDEX].FIELD.PATH=VALUE' ...] [--quiet]

BAG is an .mcap file or a rosbag2 bag folder (metadata.yaml and the .mcap file it names). For a
folder, the checks below run on its .mcap file with `rosbags` reading the folder instead
(rosbags.rosbag2.Reader / AnyReader on the directory, which go through metadata.yaml), and:
  * metadata.yaml: key rosbag2_bagfile_information, version 8, storage_identifier mcap, one
    relative file path that exists, no compression, files[0] naming that file with the bag's
    count, start and duration; the whole mapping equal to the .mcap's `rosbag2` record;
  * rosbags.rosbag2.Reader: message count, start time, duration (rosbags adds 1 ns), topics with
    their types, counts and offered QoS (parsed by rosbags) equal to the .mcap's channels.

Checks, each failure printed and counted (exit status 1 if any, 2 on bad usage):
  * raw MCAP (`mcap` package): header profile `ros2`; every schema encoding `ros2msg`; every
    channel message encoding `cdr` with an `offered_qos_profiles` metadata entry that parses as a
    YAML list; a Statistics record whose counts match the messages; a `rosbag2` metadata record
    whose `serialized_metadata` YAML parses and agrees on message count and topics;
  * `mcap_ros2.reader.read_ros2_messages` decodes every message;
  * `rosbags` (rosbags.highlevel.AnyReader on the .mcap, i.e. rosbags.rosbag2's MCAP storage)
    decodes every message;
  * both decoders see the same topics, counts, timestamps and field values (floats exactly);
  * log times are non-decreasing in both;
  * --expect TOPIC=COUNT: the topic exists with exactly COUNT messages;
  * --check 'TOPIC[INDEX].a.b=VALUE': field a.b of message INDEX (0-based, log-time order) of
    TOPIC equals VALUE (compared as a number when VALUE parses as one, else as a string).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from pathlib import Path

failures: list[str] = []


def fail(msg: str) -> None:
    failures.append(msg)
    print(f"FAIL: {msg}", file=sys.stderr)


def plain(value):
    """A decoded message (rosbags dataclass or mcap_ros2 slotted object) as plain Python."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if hasattr(value, "tolist"):  # numpy arrays of primitives
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if dataclasses.is_dataclass(value):
        return {
            f.name: plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            # rosbags keeps a type's constants (ROS names them in upper case; field names are
            # lower case) as dataclass fields; mcap_ros2 does not: compare fields only.
            if f.name != "__msgtype__" and not f.name.isupper()
        }
    if hasattr(value, "__slots__"):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    return repr(value)


def same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            fa, fb = float(a), float(b)
        except (TypeError, ValueError):
            return False
        return (math.isnan(fa) and math.isnan(fb)) or fa == fb
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def check_raw(path: Path) -> dict[str, int]:
    """Raw MCAP records; returns the message count per topic."""
    from mcap.reader import make_reader
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    counts: dict[str, int] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        if header.profile != "ros2":
            fail(f"header profile is {header.profile!r}, expected 'ros2'")
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
            return counts
        for schema in summary.schemas.values():
            if schema.encoding != "ros2msg":
                fail(f"schema {schema.name!r} has encoding {schema.encoding!r}, expected 'ros2msg'")
            if not re.fullmatch(r"\w+/msg/\w+", schema.name):
                fail(f"schema name {schema.name!r} is not pkg/msg/Type")
        for channel in summary.channels.values():
            if channel.message_encoding != "cdr":
                fail(f"topic {channel.topic}: message encoding {channel.message_encoding!r}, expected 'cdr'")
            qos = channel.metadata.get("offered_qos_profiles")
            if qos is None:
                fail(f"topic {channel.topic}: no offered_qos_profiles metadata")
            elif qos:
                parsed = yaml.load(qos)
                if not isinstance(parsed, list) or not all("reliability" in p for p in parsed):
                    fail(f"topic {channel.topic}: offered_qos_profiles is not a list of profiles: {qos!r}")
        stats = summary.statistics
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if message.data[:2] not in (b"\x00\x00", b"\x00\x01"):
                fail(f"topic {channel.topic}: message without a CDR encapsulation header")
        total = sum(counts.values())
        if stats is None:
            fail("no Statistics record")
        else:
            if stats.message_count != total:
                fail(f"Statistics message_count {stats.message_count}, file has {total}")
            by_topic = {
                summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items() if n
            }
            if by_topic != counts:
                fail(f"Statistics per channel {by_topic}, file has {counts}")
        rosbag2 = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        if len(rosbag2) != 1:
            fail(f"{len(rosbag2)} metadata records named 'rosbag2', expected 1")
        else:
            text = rosbag2[0].metadata.get("serialized_metadata")
            if text is None:
                fail("rosbag2 metadata record has no serialized_metadata")
            else:
                meta = yaml.load(text)
                if meta.get("storage_identifier") != "mcap":
                    fail(f"serialized_metadata storage_identifier {meta.get('storage_identifier')!r}")
                if meta.get("message_count") != total:
                    fail(f"serialized_metadata message_count {meta.get('message_count')}, file has {total}")
                topics = {
                    t["topic_metadata"]["name"]: t["message_count"]
                    for t in meta.get("topics_with_message_count", [])
                }
                if {k: v for k, v in topics.items() if v} != counts:
                    fail(f"serialized_metadata topics {topics}, file has {counts}")
                for t in meta.get("topics_with_message_count", []):
                    if t["topic_metadata"].get("serialization_format") != "cdr":
                        fail(f"serialized_metadata: {t['topic_metadata']['name']} not cdr")
    return counts


def read_mcap_ros2(path: Path) -> dict[str, list]:
    from mcap_ros2.reader import read_ros2_messages

    out: dict[str, list] = {}
    last = -1
    for m in read_ros2_messages(str(path)):
        if m.log_time_ns < last:
            fail(f"mcap_ros2: log time goes back at {m.channel.topic}")
        last = m.log_time_ns
        if m.schema.encoding != "ros2msg" or m.channel.message_encoding != "cdr":
            fail(f"mcap_ros2: {m.channel.topic}: encodings {m.schema.encoding}/{m.channel.message_encoding}")
        out.setdefault(m.channel.topic, []).append((m.log_time_ns, plain(m.ros_msg)))
    return out


def check_folder(folder: Path) -> Path:
    """metadata.yaml against rosbags' folder reader and the MCAP file; returns that file."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    meta_path = folder / "metadata.yaml"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} does not exist")
    doc = yaml.load(meta_path.read_text())
    info = doc["rosbag2_bagfile_information"]
    paths = info["relative_file_paths"]
    if len(paths) != 1:
        raise ValueError(f"relative_file_paths {paths!r}: expected one file")
    mcap_path = folder / paths[0]
    if info.get("version") != 8:
        fail(f"metadata.yaml version {info.get('version')!r}, expected 8")
    if info.get("storage_identifier") != "mcap":
        fail(f"metadata.yaml storage_identifier {info.get('storage_identifier')!r}")
    if info.get("compression_mode") or info.get("compression_format"):
        fail("metadata.yaml names a compression: the file is plain MCAP")
    with mcap_path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        if summary is None or len(records) != 1:
            raise ValueError(f"{mcap_path.name}: no summary or no single rosbag2 record")
        embedded = yaml.load(records[0].metadata["serialized_metadata"])
        channels = {c.topic: c for c in summary.channels.values()}
        stats = summary.statistics
    if embedded != info:
        fail(f"metadata.yaml differs from the rosbag2 record of {mcap_path.name}")
    files = info.get("files") or []
    want_file = {
        "path": paths[0],
        "starting_time": {"nanoseconds_since_epoch": stats.message_start_time},
        "duration": {"nanoseconds": stats.message_end_time - stats.message_start_time},
        "message_count": stats.message_count,
    }
    if files != [want_file]:
        fail(f"metadata.yaml files {files!r}, expected [{want_file!r}]")
    with Reader(folder) as bag:
        if bag.message_count != stats.message_count:
            fail(f"rosbags: folder has {bag.message_count} messages, MCAP {stats.message_count}")
        if bag.start_time != stats.message_start_time:
            fail(f"rosbags: start {bag.start_time}, MCAP {stats.message_start_time}")
        # rosbags counts the duration inclusive of the last nanosecond.
        if bag.duration != stats.message_end_time - stats.message_start_time + 1:
            fail(f"rosbags: duration {bag.duration}")
        topics = {c.topic: c for c in bag.connections}
        if set(topics) != set(channels):
            fail(f"rosbags: topics {sorted(topics)}, MCAP {sorted(channels)}")
        for name in sorted(set(topics) & set(channels)):
            conn, channel = topics[name], channels[name]
            schema = summary.schemas[channel.schema_id]
            if conn.msgtype != schema.name:
                fail(f"rosbags: {name} has type {conn.msgtype}, MCAP {schema.name}")
            if conn.msgcount != stats.channel_message_counts.get(channel.id, 0):
                fail(f"rosbags: {name} count {conn.msgcount}")
            if conn.ext.serialization_format != "cdr":
                fail(f"rosbags: {name} serialization {conn.ext.serialization_format}")
            # The QoS the folder offers is the channel's, as rosbags parses both.
            from rosbags.rosbag2.metadata import parse_qos

            offered = channel.metadata.get("offered_qos_profiles", "")
            if conn.ext.offered_qos_profiles != parse_qos(offered):
                fail(f"rosbags: {name} QoS {conn.ext.offered_qos_profiles} vs channel {offered!r}")
            if offered and not conn.ext.offered_qos_profiles:
                fail(f"rosbags: {name} QoS not parsed")
    return mcap_path


def read_rosbags(path: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    last = -1
    with AnyReader([path]) as reader:
        for connection, timestamp, raw in reader.messages():
            if timestamp < last:
                fail(f"rosbags: log time goes back at {connection.topic}")
            last = timestamp
            msg = reader.deserialize(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((timestamp, plain(msg)))
    return out


def field(value, path: str):
    for part in path.split("."):
        if isinstance(value, dict) and part in value:
            value = value[part]
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            raise KeyError(part)
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    parser.add_argument("file", type=Path)
    parser.add_argument("--expect", action="append", default=[], metavar="TOPIC=COUNT")
    parser.add_argument("--check", action="append", default=[], metavar="TOPIC[INDEX].FIELD=VALUE")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args()
    path: Path = args.file
    if not path.is_file() and not path.is_dir():
        print(f"no such file or folder: {path}", file=sys.stderr)
        return 2

    # A folder: the MCAP readers read its file, rosbags reads the folder.
    file, bag = path, path
    if path.is_dir():
        try:
            file = check_folder(path)
        except Exception as exc:  # any reader error is a failure of the bag
            fail(f"folder: {type(exc).__name__}: {exc}")
            print(f"{path}: {len(failures)} failure(s)", file=sys.stderr)
            return 1
    steps = [
        ("raw mcap", check_raw, file),
        ("mcap_ros2", read_mcap_ros2, file),
        ("rosbags", read_rosbags, bag),
    ]
    results = {}
    for name, step, target in steps:
        try:
            results[name] = step(target)
        except Exception as exc:  # any reader error is a failure of the bag
            fail(f"{name}: {type(exc).__name__}: {exc}")
            results[name] = None

    raw, m2, rb = results["raw mcap"], results["mcap_ros2"], results["rosbags"]
    if m2 is not None and rb is not None:
        if set(m2) != set(rb):
            fail(f"topics differ: mcap_ros2 {sorted(m2)} vs rosbags {sorted(rb)}")
        for topic in sorted(set(m2) & set(rb)):
            a, b = m2[topic], rb[topic]
            if len(a) != len(b):
                fail(f"{topic}: mcap_ros2 decoded {len(a)}, rosbags {len(b)}")
                continue
            for i, ((ta, va), (tb, vb)) in enumerate(zip(a, b)):
                if ta != tb or not same(va, vb):
                    fail(f"{topic}[{i}]: decoders disagree: {ta} {va} vs {tb} {vb}")
                    break
    if raw is not None and m2 is not None:
        decoded = {t: len(v) for t, v in m2.items()}
        if decoded != raw:
            fail(f"decoded counts {decoded} differ from raw counts {raw}")

    counts = raw or {}
    for spec in args.expect:
        topic, _, want = spec.rpartition("=")
        if not topic or not want.isdigit():
            print(f"bad --expect {spec!r}: use TOPIC=COUNT", file=sys.stderr)
            return 2
        if counts.get(topic, 0) != int(want):
            fail(f"--expect {topic}={want}: bag has {counts.get(topic, 0)}")

    for spec in args.check:
        match = re.fullmatch(r"(/[^\[]+)\[(\d+)\]\.([\w.]+)=(.*)", spec)
        if not match:
            print(f"bad --check {spec!r}: use TOPIC[INDEX].FIELD=VALUE", file=sys.stderr)
            return 2
        topic, index, path_, want = match.group(1), int(match.group(2)), match.group(3), match.group(4)
        for name, decoded in (("mcap_ros2", m2), ("rosbags", rb)):
            if decoded is None:
                continue
            try:
                got = field(decoded[topic][index][1], path_)
            except (KeyError, IndexError) as exc:
                fail(f"--check {spec}: {name} has no such field or message ({exc})")
                continue
            try:
                ok = float(got) == float(want)
            except (TypeError, ValueError):
                ok = str(got) == want
            if not ok:
                fail(f"--check {spec}: {name} decoded {got!r}")

    if failures:
        print(f"{path}: {len(failures)} failure(s)", file=sys.stderr)
        return 1
    if not args.quiet:
        total = sum(counts.values())
        topics = ", ".join(f"{t}={n}" for t, n in sorted(counts.items()))
        print(f"{path}: OK: ros2 bag, {total} messages decoded by mcap_ros2 and rosbags ({topics})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
