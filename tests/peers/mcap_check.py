#!/usr/bin/env python3
"""Peer check: the reference `mcap` Python library reads an MCAP file we wrote.

Usage: mcap_check.py FILE [--expect TOPIC=COUNT ...] [--schema TOPIC=NAME ...]

Reads FILE twice (the summary, then every message in order), checks that every
channel is JSON with a JSON Schema (what Foxglove plots), that every message
parses as JSON, that `/can/raw` messages have the `srx.CanFrame` fields, and
that the counts per topic match the summary and the expectations given.
Prints one JSON line with the counts per topic; exits 1 with one line per
problem otherwise.
"""
import json
import sys

from mcap.reader import make_reader

CAN_FIELDS = {"t", "id", "extended", "kind", "dlc", "data", "hex"}


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    path = argv[1]
    expect, schemas = {}, {}
    args = argv[2:]
    while args:
        flag, value, args = args[0], args[1] if len(args) > 1 else "", args[2:]
        topic, _, rhs = value.partition("=")
        if flag == "--expect":
            expect[topic] = int(rhs)
        elif flag == "--schema":
            schemas[topic] = rhs
        else:
            print(f"unknown option {flag}", file=sys.stderr)
            return 2
    problems = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            problems.append("no summary section")
            channel_counts = {}
        else:
            channel_counts = dict(summary.statistics.channel_message_counts)
        by_topic = {}
        for ch in (summary.channels.values() if summary else []):
            sch = summary.schemas.get(ch.schema_id)
            if ch.message_encoding != "json":
                problems.append(f"{ch.topic}: message encoding {ch.message_encoding!r}, want 'json'")
            if sch is None or sch.encoding != "jsonschema":
                problems.append(f"{ch.topic}: schema encoding is not 'jsonschema'")
            else:
                try:
                    json.loads(sch.data)
                except ValueError as e:
                    problems.append(f"{ch.topic}: schema {sch.name} is not JSON: {e}")
                if ch.topic in schemas and sch.name != schemas[ch.topic]:
                    problems.append(f"{ch.topic}: schema {sch.name!r}, want {schemas[ch.topic]!r}")
            by_topic[ch.topic] = channel_counts.get(ch.id, 0)

        counts = {}
        last_time = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            try:
                body = json.loads(message.data)
            except ValueError as e:
                problems.append(f"{channel.topic} #{message.sequence}: not JSON: {e}")
                continue
            if channel.topic == "/can/raw":
                missing = CAN_FIELDS - set(body)
                if missing:
                    problems.append(f"/can/raw #{message.sequence}: missing {sorted(missing)}")
                elif bytes(body["data"]).hex() != body["hex"]:
                    problems.append(f"/can/raw #{message.sequence}: data and hex disagree")
            if message.log_time < last_time.get(channel.topic, 0):
                problems.append(f"{channel.topic} #{message.sequence}: log time goes back")
            last_time[channel.topic] = message.log_time

    for topic, n in by_topic.items():
        if counts.get(topic, 0) != n:
            problems.append(f"{topic}: summary says {n} messages, read {counts.get(topic, 0)}")
    for topic, n in expect.items():
        if counts.get(topic, 0) != n:
            problems.append(f"{topic}: expected {n} messages, read {counts.get(topic, 0)}")
    for topic in schemas:
        if topic not in by_topic:
            problems.append(f"{topic}: no such channel")
    if problems:
        for p in problems:
            print(f"{path}: {p}", file=sys.stderr)
        return 1
    print(json.dumps({"file": path, "counts": counts}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
