#!/usr/bin/env python3
"""A Foxglove WebSocket client of `cis-monitor --foxglove-ws`, speaking the
Foxglove WebSocket protocol as the `foxglove` SDK 0.30 serves it: subprotocol
`foxglove.sdk.v1` (schemas inline in `advertise`; the SDK negotiates only
`foxglove.sdk.v1` and `foxglove.sdk.v1.1`, and refuses a client offering
only `foxglove.websocket.v1` with HTTP 400). Reads `serverInfo`
and `advertise`, subscribes to the chosen topics and decodes the binary
`messageData` frames (opcode 1, u32 subscription id, u64 log time, then the
JSON payload). Prints one JSON object per line: the server info, the
channels advertised, then each message with its topic and log time, and a
summary. With --validate, checks each message against the JSON Schema its
channel advertised.

    python foxglove_live.py --url ws://127.0.0.1:8765 --topic /cis/veh1/scene
"""

import argparse
import json
import struct
import sys
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1
# opcode (u8), subscription id (u32), log time (u64), little-endian.
MESSAGE_DATA_HEADER = struct.Struct("<BIQ")


def log(text):
    print(f"foxglove_live: {text}", file=sys.stderr, flush=True)


def connect_with_retries(url, timeout_s):
    """The server may still be starting: retry until `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return connect(url, subprotocols=[SUBPROTOCOL], max_size=None, open_timeout=5)
        except (OSError, TimeoutError) as error:
            if time.monotonic() > deadline:
                raise SystemExit(f"foxglove_live: cannot connect to {url}: {error}")
            time.sleep(0.2)


def next_json(ws, op, timeout_s):
    """The next text message, which must be `op`."""
    text = ws.recv(timeout=timeout_s)
    if not isinstance(text, str):
        raise SystemExit(f"foxglove_live: expected {op}, got a binary frame")
    message = json.loads(text)
    if message.get("op") != op:
        raise SystemExit(f"foxglove_live: expected {op}, got {message.get('op')}")
    return message


def validators(channels):
    """A JSON Schema validator per channel id, from the advertised schemas."""
    import jsonschema

    out = {}
    for channel in channels:
        if channel.get("schemaEncoding") != "jsonschema":
            raise SystemExit(f"foxglove_live: {channel['topic']}: not a JSON Schema")
        schema = json.loads(channel["schema"])
        out[channel["id"]] = jsonschema.Draft202012Validator(schema)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", required=True, help="ws://HOST:PORT")
    parser.add_argument("--topic", action="append", required=True, help="topic to subscribe to (repeatable)")
    parser.add_argument("--connect-timeout", type=float, default=30.0, help="s")
    parser.add_argument("--idle-timeout", type=float, default=20.0, help="stop after this long with no message, s")
    parser.add_argument("--validate", action="store_true", help="check messages against their schemas")
    args = parser.parse_args()

    # The connection closes when the block ends.
    with connect_with_retries(args.url, args.connect_timeout) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            raise SystemExit(f"foxglove_live: the server chose subprotocol {ws.subprotocol!r}")
        info = next_json(ws, "serverInfo", 10)
        print(json.dumps({"serverInfo": info}), flush=True)
        channels = next_json(ws, "advertise", 10)["channels"]
        print(json.dumps({"advertise": channels}), flush=True)
        by_topic = {c["topic"]: c for c in channels}
        missing = [t for t in args.topic if t not in by_topic]
        if missing:
            raise SystemExit(f"foxglove_live: not advertised: {missing}")
        check = validators(channels) if args.validate else {}
        # Subscription ids are the client's: here the topic's index.
        subscriptions = [{"id": i, "channelId": by_topic[t]["id"]} for i, t in enumerate(args.topic)]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        log("subscribed")

        received = {t: 0 for t in args.topic}
        closed = "idle"
        while True:
            try:
                frame = ws.recv(timeout=args.idle_timeout)
            except TimeoutError:
                break
            except ConnectionClosed:
                closed = "closed by the server"
                break
            if isinstance(frame, str):
                # Status and other control messages: shown, not counted.
                print(json.dumps({"control": json.loads(frame)}), flush=True)
                continue
            opcode, subscription, log_time_ns = MESSAGE_DATA_HEADER.unpack_from(frame)
            if opcode != MESSAGE_DATA:
                print(json.dumps({"binary_opcode": opcode}), flush=True)
                continue
            if subscription >= len(subscriptions):
                raise SystemExit(f"foxglove_live: messageData of unknown subscription {subscription}")
            topic = args.topic[subscription]
            message = json.loads(frame[MESSAGE_DATA_HEADER.size:])
            channel_id = by_topic[topic]["id"]
            if channel_id in check:
                errors = [e.message for e in check[channel_id].iter_errors(message)]
                if errors:
                    raise SystemExit(f"foxglove_live: {topic} does not fit its schema: {errors[:3]}")
            received[topic] += 1
            print(json.dumps({"topic": topic, "log_time_ns": log_time_ns, "message": message}), flush=True)
    print(json.dumps({"summary": {"received": received, "end": closed}}), flush=True)


if __name__ == "__main__":
    main()
