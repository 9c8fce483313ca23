#!/usr/bin/env python3
"""Reads coop MCAP files with the reference Python readers, independently of coop's code.

Usage: read_mcap.py FILE.mcap [FILE.mcap ...]

For each file, every record is read in file order with ``mcap.stream_reader.StreamReader``
(chunk CRCs checked) and EVERY message is decoded through its embedded ``ros2msg`` schema
with ``mcap_ros2.decoder.DecoderFactory``. A message that does not decode, or a channel
without the ``offered_qos_profiles`` key the ``ros2`` profile requires, is a hard error
(exit status 1). A file that stops early (a killed process) is not: reading stops at the
first incomplete record and the file is reported with ``"complete": false``.

The counts are cross-checked with a second reader: for a complete file ``make_reader`` (which
uses the summary) must decode the same number of messages per topic and agree with the
summary statistics; for an unfinished file ``NonSeekingReader.iter_decoded_messages
(log_time_order=False)`` (``make_reader`` yields nothing for such a file) must decode the
same messages before it stops.

Prints JSON: {file: {"complete", "stopped", "channels": {topic: count}, "messages",
"schemas", "attachments", "metadata", "loop_stats": {topic: {"is_final", "ticks",
"overruns", "allocations"} of the topic's last coop_msgs/msg/LoopStats}}}.
"""

import json
import struct
import sys
from collections import Counter

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import (
    Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema,
)
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

# The loop's own statistics: the fields of each topic's last one that the report carries.
LOOP_STATS = "coop_msgs/msg/LoopStats"
LOOP_FIELDS = ("is_final", "ticks", "overruns", "allocations")

# What a truncated stream raises when it runs out of bytes mid-record.
TRUNCATION_ERRORS = (McapError, EOFError, struct.error, ValueError)


class DecodeFailure(Exception):
    """A message that does not decode through its schema: always fatal."""


def stream_file(path):
    """Reads every record of `path`, decoding every message; returns the report dict."""
    factory = DecoderFactory()
    schemas, channels = {}, {}
    counts = Counter()
    metadata, attachments = [], []
    loop_stats = {}
    complete, stopped, in_summary, profile = False, None, False, None
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Header):
                    profile = record.profile
                elif isinstance(record, DataEnd):
                    in_summary = True
                elif isinstance(record, Schema) and not in_summary:
                    schemas.setdefault(record.id, record)
                elif isinstance(record, Channel) and not in_summary:
                    # The ros2 profile (the header's) requires this key on every channel.
                    if profile == "ros2" and "offered_qos_profiles" not in record.metadata:
                        raise DecodeFailure(
                            f"channel {record.topic} lacks offered_qos_profiles (ros2 profile)"
                        )
                    channels.setdefault(record.id, record)
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise DecodeFailure(f"message on unknown channel {record.channel_id}")
                    schema = schemas.get(channel.schema_id)
                    try:
                        decoder = factory.decoder_for(channel.message_encoding, schema)
                    except Exception as e:  # a schema that does not parse is fatal
                        raise DecodeFailure(
                            f"schema {schema and schema.name} of {channel.topic}: "
                            f"{type(e).__name__}: {e}"
                        ) from e
                    if decoder is None:
                        raise DecodeFailure(
                            f"no decoder for {channel.topic} "
                            f"({channel.message_encoding}, {schema and schema.encoding})"
                        )
                    try:
                        decoded = decoder(record.data)
                    except Exception as e:  # any decoder failure is fatal
                        raise DecodeFailure(
                            f"{channel.topic} seq {record.sequence} "
                            f"({schema.name}): {type(e).__name__}: {e}"
                        ) from e
                    counts[channel.topic] += 1
                    if schema.name == LOOP_STATS:
                        loop_stats[channel.topic] = {f: getattr(decoded, f) for f in LOOP_FIELDS}
                elif isinstance(record, Metadata):
                    metadata.append({"name": record.name, "values": dict(record.metadata)})
                elif isinstance(record, Attachment):
                    attachments.append(
                        {"name": record.name, "media_type": record.media_type,
                         "size": len(record.data)}
                    )
                elif isinstance(record, Footer):
                    complete = True
        except DecodeFailure:
            raise
        except TRUNCATION_ERRORS as e:
            stopped = f"{type(e).__name__}: {e}"
            complete = False
    return {
        "complete": complete,
        "stopped": stopped,
        "channels": dict(sorted(counts.items())),
        "messages": sum(counts.values()),
        "schemas": sorted({s.name for s in schemas.values()}),
        "attachments": attachments,
        "metadata": metadata,
        "loop_stats": loop_stats,
    }


def cross_check(path, report):
    """Decodes the file again with the high-level readers and compares the counts."""
    counts = Counter()
    with open(path, "rb") as f:
        if report["complete"]:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise DecodeFailure("complete file without summary statistics")
            for _schema, channel, _message, _decoded in reader.iter_decoded_messages():
                counts[channel.topic] += 1
            by_topic = Counter()
            for cid, n in summary.statistics.channel_message_counts.items():
                by_topic[summary.channels[cid].topic] += n
            if by_topic != Counter(report["channels"]):
                raise DecodeFailure(f"summary statistics {dict(by_topic)} != streamed counts")
        else:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            try:
                for _schema, channel, _message, _decoded in reader.iter_decoded_messages(
                    log_time_order=False
                ):
                    counts[channel.topic] += 1
            except TRUNCATION_ERRORS:
                pass
    if counts != Counter(report["channels"]):
        raise DecodeFailure(
            f"high-level reader decoded {dict(counts)}, stream gave {report['channels']}"
        )


def main(paths):
    if not paths:
        print(__doc__, file=sys.stderr)
        return 2
    out = {}
    for path in paths:
        try:
            report = stream_file(path)
            cross_check(path, report)
        except DecodeFailure as e:
            print(f"read_mcap.py: {path}: {e}", file=sys.stderr)
            return 1
        except OSError as e:
            print(f"read_mcap.py: cannot read {path}: {e}", file=sys.stderr)
            return 1
        except TRUNCATION_ERRORS as e:
            print(f"read_mcap.py: {path} is not a readable MCAP file: {e}", file=sys.stderr)
            return 1
        out[path] = report
    json.dump(out, sys.stdout, indent=1, sort_keys=True)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
