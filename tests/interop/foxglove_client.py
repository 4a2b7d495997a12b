#!/usr/bin/env python3
"""A Foxglove WebSocket client that is not ours: `websockets` speaks the WebSocket protocol,
`mcap_ros2` (mcap-ros2-support) decodes the CDR payloads against the ros2msg schema the server
advertises. Used by tests/tests/foxglove_live.rs against `fgmpc run --foxglove`.

Usage:
    python3 tests/interop/foxglove_client.py ws://127.0.0.1:PORT TOPIC [TOPIC ...]
        [--count N] [--connect-timeout S]

Connects (retrying while nothing listens yet, at most --connect-timeout seconds) with subprotocol
`foxglove.sdk.v1` (see SUBPROTOCOL), reads `serverInfo` and the `advertise`d channels, subscribes to the
channels of TOPICs, and decodes every binary `messageData` frame (opcode 1: subscription id u32,
log time u64, payload, little endian). Stops when every TOPIC has N messages or the server
closes the connection. Prints one JSON object per line on stdout:
  {"op": "serverInfo", ...the server's message}
  {"op": "advertise", "channels": [{id, topic, encoding, schemaName, schemaEncoding, schema}]}
  {"op": "message", "topic", "log_time", "payload_hex", "type", "fields": {...decoded...}}
  {"op": "end", "counts": {topic: n}, "closed_by_server": bool}
Exits 1 (after printing why on stderr) when a TOPIC is not advertised, an advertised channel is
not cdr/ros2msg, a frame is malformed, or a payload does not decode.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import struct
import sys

import websockets
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

# The Foxglove WebSocket protocol under the name Foxglove's SDK negotiates (0.30: "foxglove.sdk.v1",
# the messages of "foxglove.websocket.v1" under a new name, channels with inline schemas; the
# SDK no longer accepts the old name). Not "foxglove.sdk.v1.1", whose advertisements refer to a
# schema table instead.
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01


def plain(value):
    """A decoded ROS message (mcap_ros2's dynamic classes) as JSON-able data."""
    if hasattr(value, "__slots__"):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def emit(obj) -> None:
    print(json.dumps(obj), flush=True)


def die(msg: str) -> None:
    print(f"foxglove_client: {msg}", file=sys.stderr, flush=True)
    sys.exit(1)


async def connect(url: str, timeout: float):
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while True:
        try:
            return await websockets.connect(
                url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=10
            )
        except websockets.exceptions.InvalidHandshake as e:
            die(f"{url} refused the WebSocket handshake for {SUBPROTOCOL}: {e}")
        except (OSError, asyncio.TimeoutError) as e:
            if loop.time() > deadline:
                die(f"cannot connect to {url}: {e}")
            await asyncio.sleep(0.1)


async def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("topics", nargs="+")
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--connect-timeout", type=float, default=60.0)
    args = ap.parse_args()

    ws = await connect(args.url, args.connect_timeout)
    if ws.subprotocol != SUBPROTOCOL:
        die(f"server chose subprotocol {ws.subprotocol!r}, expected {SUBPROTOCOL}")
    factory = DecoderFactory()
    by_topic = {}  # topic -> channel
    decoders = {}  # subscription id -> (topic, type, decoder)
    counts = {t: 0 for t in args.topics}
    next_sub = 1
    closed_by_server = False

    def done() -> bool:
        return all(n >= args.count for n in counts.values())

    try:
        while not done():
            try:
                frame = await ws.recv()
            except websockets.exceptions.ConnectionClosed:
                closed_by_server = True
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                op = msg.get("op")
                if op == "serverInfo":
                    emit(msg)
                elif op == "advertise":
                    emit(
                        {
                            "op": "advertise",
                            "channels": [
                                {
                                    k: c.get(k)
                                    for k in (
                                        "id",
                                        "topic",
                                        "encoding",
                                        "schemaName",
                                        "schemaEncoding",
                                        "schema",
                                    )
                                }
                                for c in msg["channels"]
                            ],
                        }
                    )
                    subscriptions = []
                    for c in msg["channels"]:
                        if c["topic"] not in counts or c["topic"] in by_topic:
                            continue
                        if c.get("encoding") != "cdr" or c.get("schemaEncoding") != "ros2msg":
                            die(
                                f"{c['topic']}: encoding {c.get('encoding')!r} / schemaEncoding "
                                f"{c.get('schemaEncoding')!r}, expected cdr / ros2msg"
                            )
                        schema = Schema(
                            id=c["id"],
                            name=c["schemaName"],
                            encoding="ros2msg",
                            data=c["schema"].encode(),
                        )
                        decoder = factory.decoder_for("cdr", schema)
                        if decoder is None:
                            die(f"{c['topic']}: mcap_ros2 has no decoder for {c['schemaName']}")
                        by_topic[c["topic"]] = c
                        decoders[next_sub] = (c["topic"], c["schemaName"], decoder)
                        subscriptions.append({"id": next_sub, "channelId": c["id"]})
                        next_sub += 1
                    if subscriptions:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
                # Other control messages (status, unadvertise, ...) are not needed here.
                continue
            if len(frame) < 13 or frame[0] != MESSAGE_DATA:
                if frame and frame[0] != MESSAGE_DATA:
                    continue  # time or other binary opcodes
                die(f"malformed messageData frame of {len(frame)} bytes")
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            if sub not in decoders:
                die(f"messageData for unknown subscription {sub}")
            topic, type_name, decoder = decoders[sub]
            payload = bytes(frame[13:])
            try:
                decoded = decoder(payload)
            except Exception as e:  # noqa: BLE001 - any decoding failure is the finding
                die(f"{topic}: payload of {len(payload)} bytes does not decode as {type_name}: {e}")
            if counts[topic] >= args.count:
                continue
            counts[topic] += 1
            emit(
                {
                    "op": "message",
                    "topic": topic,
                    "type": type_name,
                    "log_time": log_time,
                    "payload_hex": payload.hex(),
                    "fields": plain(decoded),
                }
            )
    finally:
        await ws.close()
    missing = [t for t in args.topics if t not in by_topic]
    emit({"op": "end", "counts": counts, "closed_by_server": closed_by_server})
    if missing:
        die(f"not advertised: {missing}")


if __name__ == "__main__":
    asyncio.run(main())
