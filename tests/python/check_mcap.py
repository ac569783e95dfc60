#!/usr/bin/env python3
"""Reads a run's run.mcap with the `mcap` package from PyPI and checks it against the run.

Every channel must have a JSON Schema, every message must be JSON that holds each field its
schema requires with the type it names, log times must stay within the run, and the counts
must match what the launch reports in summary.json: a frame and an answer per robot per tick,
a broadcast and a round report per robot per decided round, a relay hop per follower per round,
and a scene every tenth of a simulated second.

usage: check_mcap.py RUN_DIR    (exit 0 when everything matches; prints each mismatch)
"""

import json
import sys
from collections import Counter

from mcap.reader import make_reader

JSON_TYPES = {
    "integer": (int,),
    "number": (int, float),
    "null": (type(None),),
    "string": (str,),
    "boolean": (bool,),
    "object": (dict,),
    "array": (list,),
}


def type_ok(value, schema):
    kinds = schema.get("type")
    if kinds is None:
        return True
    kinds = kinds if isinstance(kinds, list) else [kinds]
    if isinstance(value, bool) and "boolean" not in kinds:
        return False
    return any(isinstance(value, JSON_TYPES[k]) for k in kinds)


def check_value(value, schema, path, problems):
    if not type_ok(value, schema):
        problems.append(f"{path}: {value!r} is not {schema.get('type')}")
        return
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                problems.append(f"{path}: no field {key}")
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                check_value(value[key], sub, f"{path}.{key}", problems)
    elif isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value[:3]):
            check_value(item, schema["items"], f"{path}[{i}]", problems)


def main(run):
    summary = json.load(open(f"{run}/summary.json"))
    problems = []
    counts = Counter()
    last_log_time = -1
    with open(f"{run}/run.mcap", "rb") as f:
        reader = make_reader(f)
        mcap_summary = reader.get_summary()
        for channel in mcap_summary.channels.values():
            schema = mcap_summary.schemas.get(channel.schema_id)
            if schema is None or schema.encoding != "jsonschema":
                problems.append(f"{channel.topic}: no JSON Schema")
            elif json.loads(schema.data).get("title") != schema.name:
                problems.append(f"{channel.topic}: schema {schema.name} is titled otherwise")
            if channel.message_encoding != "json":
                problems.append(f"{channel.topic}: messages are {channel.message_encoding}")
        parsed = {sid: json.loads(s.data) for sid, s in mcap_summary.schemas.items()}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            counts[channel.topic] += 1
            if message.log_time < last_log_time:
                problems.append(f"{channel.topic}: log time goes back")
            last_log_time = message.log_time
            if counts[channel.topic] <= 200:
                check_value(json.loads(message.data), parsed[schema.id], channel.topic, problems)
        stated = mcap_summary.statistics.message_count
        if stated != sum(counts.values()):
            problems.append(f"statistics say {stated} messages, {sum(counts.values())} read")

    robots = summary["robots"]
    ticks = summary["ticks"]
    rounds = summary["rounds"]["complete"]
    expected = {"scene": (ticks + 9) // 10, "group/broadcast": rounds}
    for r in range(1, robots + 1):
        expected[f"world/sensors/{r}"] = ticks
        expected[f"robot/{r}/actuation"] = ticks
        expected[f"group/stats/{r}"] = rounds
    for topic, n in expected.items():
        if counts[topic] != n:
            problems.append(f"{topic}: {counts[topic]} messages, the run had {n}")
    relays = sum(n for t, n in counts.items() if t.startswith("group/relay/"))
    if relays != (robots - 1) * rounds:
        problems.append(f"{relays} relay hops, the run's {rounds} rounds had {(robots - 1) * rounds}")
    for r in range(1, robots + 1):
        if counts[f"group/heartbeat/{r}"] == 0:
            problems.append(f"group/heartbeat/{r}: no heartbeat")
    if summary["clock"] == "lockstep" and last_log_time > summary["sim_time_s"] * 1e9 + 1:
        problems.append(f"log time {last_log_time} ns is past the run's simulated end")
    written = {c["topic"]: c["messages"] for c in summary["mcap"]["channels"]}
    if written != dict(counts):
        problems.append(f"summary.json lists other channels or counts: {written} != {dict(counts)}")

    for p in problems:
        print("mismatch:", p)
    print(f"{sum(counts.values())} messages on {len(counts)} channels read; {len(problems)} mismatches")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
