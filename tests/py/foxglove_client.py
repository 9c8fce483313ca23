#!/usr/bin/env python3
"""A Foxglove WebSocket client, independent of coop: the external check of `coop launch
--foxglove` (tests/tests/foxglove.rs).

    foxglove_client.py URL COUNT TOPIC [TOPIC ...] [--layout FILE]

Connects to URL (retrying for 15 s while the server starts) with the `foxglove.sdk.v1`
subprotocol, reads the server's `advertise` messages, subscribes to each TOPIC and
decodes COUNT messages of each through the schema the server advertised (ros2msg + cdr
with `mcap_ros2`'s decoder, json with the standard library). Prints one JSON object:
`{"advertised": [topics], "messages": {topic: [decoded message as a dict, ...]},
"layout_topics": [...]}` (the topics a Foxglove layout's panels name, if --layout is
given). The WebSocket framing (RFC 6455) is done here with the standard library, so
the check needs no WebSocket package.
"""

import base64
import json
import math
import os
import re
import socket
import struct
import sys
import time
from urllib.parse import urlparse

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

SUBPROTOCOL = "foxglove.sdk.v1"


class Ws:
    """A minimal WebSocket client: text and binary frames, client-side masking."""

    def __init__(self, url, deadline):
        u = urlparse(url)
        while True:
            try:
                self.sock = socket.create_connection((u.hostname, u.port), timeout=5)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (
            f"GET {u.path or '/'} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\n"
            "Upgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n"
        )
        self.sock.sendall(request.encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise RuntimeError(f"handshake: connection closed after {head!r}")
            head += chunk
        head, self.buf = head.split(b"\r\n\r\n", 1)
        status = head.split(b"\r\n")[0]
        if b" 101 " not in status:
            raise RuntimeError(f"handshake refused: {head.decode(errors='replace')}")
        if SUBPROTOCOL.encode() not in head:
            raise RuntimeError(f"server did not accept {SUBPROTOCOL}: {head!r}")

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise RuntimeError("connection closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv(self):
        """The next complete message: (opcode, payload bytes)."""
        parts, first_op = [], None
        while True:
            b0, b1 = self._read(2)
            op, fin, n = b0 & 0x0F, b0 & 0x80, b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            mask = self._read(4) if b1 & 0x80 else None
            data = self._read(n)
            if mask:
                data = bytes(c ^ mask[i % 4] for i, c in enumerate(data))
            if op == 0x9:  # ping
                self.send(0xA, data)
                continue
            if op == 0x8:
                raise RuntimeError("server closed the connection")
            if op in (0x1, 0x2):
                first_op = op
            parts.append(data)
            if fin:
                return first_op, b"".join(parts)

    def send(self, op, data):
        mask = os.urandom(4)
        n = len(data)
        if n < 126:
            head = bytes([0x80 | op, 0x80 | n])
        elif n < 65536:
            head = bytes([0x80 | op, 0x80 | 126]) + struct.pack(">H", n)
        else:
            head = bytes([0x80 | op, 0x80 | 127]) + struct.pack(">Q", n)
        body = bytes(c ^ mask[i % 4] for i, c in enumerate(data))
        self.sock.sendall(head + mask + body)


def to_plain(value):
    """A decoded ROS 2 message as JSON-friendly dicts and lists (non-finite floats as
    strings)."""
    if hasattr(value, "__slots__"):
        return {k: to_plain(getattr(value, k)) for k in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)  # JSON has no NaN: "nan", "inf"
    return value


def layout_topics(path):
    """The topics named by the message paths of a Foxglove layout's panels."""
    with open(path) as f:
        text = f.read()
    json.loads(text)  # it must be valid JSON
    return sorted(set(re.findall(r'\\"([^"\\]+)\\"\.', text)))


def main():
    args = sys.argv[1:]
    layout = None
    if "--layout" in args:
        i = args.index("--layout")
        layout = args[i + 1]
        del args[i : i + 2]
    url, count, topics = args[0], int(args[1]), args[2:]
    deadline = time.monotonic() + 15
    ws = Ws(url, deadline)
    channels = {}
    decoders = {}
    factory = DecoderFactory()
    messages = {t: [] for t in topics}
    subscribed = {}
    while time.monotonic() < deadline + 30:
        op, data = ws.recv()
        if op == 0x1:
            msg = json.loads(data)
            if msg.get("op") != "advertise":
                continue
            for ch in msg["channels"]:
                channels[ch["topic"]] = ch
                if ch["topic"] in topics and ch["topic"] not in subscribed.values():
                    sub_id = len(subscribed) + 1
                    subscribed[sub_id] = ch["topic"]
                    if ch["encoding"] == "cdr":
                        schema = Schema(
                            id=ch["id"],
                            name=ch["schemaName"],
                            encoding=ch["schemaEncoding"],
                            data=ch["schema"].encode(),
                        )
                        decoders[sub_id] = factory.decoder_for("cdr", schema)
                    else:
                        decoders[sub_id] = lambda b: json.loads(b)
                    sub = {"op": "subscribe", "subscriptions": [{"id": sub_id, "channelId": ch["id"]}]}
                    ws.send(0x1, json.dumps(sub).encode())
        elif op == 0x2 and data[0] == 0x01:
            sub_id, _log_time = struct.unpack_from("<IQ", data, 1)
            topic = subscribed.get(sub_id)
            if topic is None or len(messages[topic]) >= count:
                continue
            messages[topic].append(to_plain(decoders[sub_id](data[13:])))
            if all(len(v) >= count for v in messages.values()):
                break
    out = {"advertised": sorted(channels), "messages": messages}
    if layout:
        out["layout_topics"] = layout_topics(layout)
    print(json.dumps(out, allow_nan=False))


if __name__ == "__main__":
    main()
