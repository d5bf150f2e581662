"""Checks a roverhat recording with the official MCAP reader (PyPI `mcap`).

Usage: python3 mcap_check.py FILE.mcap

Opens the file, lists its channels with their schema and message
encodings, decodes every message as JSON and checks that it has every
field its channel's JSON Schema requires. Prints one JSON object (channel
listing and message count) and exits 0; any failure raises.
"""

import json
import sys

from mcap.reader import make_reader


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        channels = {}
        required = {}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema", (channel.topic, schema.encoding)
            assert channel.message_encoding == "json", channel.topic
            doc = json.loads(schema.data)
            assert doc.get("type") == "object", channel.topic
            required[channel.id] = doc.get("required", [])
            channels[channel.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "message_encoding": channel.message_encoding,
                "count": 0,
            }
        messages = 0
        for _schema, channel, message in reader.iter_messages():
            value = json.loads(message.data)
            missing = [k for k in required[channel.id] if k not in value]
            assert not missing, (channel.topic, message.sequence, missing)
            assert message.log_time > 0
            channels[channel.topic]["count"] += 1
            messages += 1
        stats = summary.statistics
        assert stats is not None and stats.message_count == messages, "statistics"
    print(json.dumps({"channels": channels, "messages": messages}))


if __name__ == "__main__":
    main(sys.argv[1])
