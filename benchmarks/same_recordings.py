"""Say whether two recordings hold the same messages, metadata and attachments, as mcap's own reader reads them.

    python benchmarks/same_recordings.py OLD.mcap NEW.mcap [OLD2.mcap NEW2.mcap ...]

For each pair: the messages of every channel in log-time order (topic, log and publish time, sequence,
payload bytes: the same bytes decode to the same message in either encoding), the schemas and channels,
every metadata record and attachment, and whether the files are byte-identical (and if not, how many
bytes each has). Exit status 1 when any pair differs in what a reader sees. The plan's speed work keeps
what is written the same (issue 17); this is the check.
"""

import sys

from mcap.reader import make_reader


def contents(path):
    """Return ``(messages, metadata, attachments)`` of a recording as mcap's reader gives them."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        messages = [(channel.topic, channel.message_encoding, schema.name if schema else "", message.log_time,
                     message.publish_time, message.sequence, bytes(message.data))
                    for schema, channel, message in reader.iter_messages(log_time_order=True)]
        metadata = sorted((m.name, sorted(m.metadata.items())) for m in reader.iter_metadata())
        attachments = sorted((a.name, a.media_type, a.log_time, bytes(a.data)) for a in reader.iter_attachments())
    return messages, metadata, attachments


def compare(old, new):
    """Return a line comparing two recordings and whether a reader sees the same in both."""
    a, b = contents(old), contents(new)
    same = a == b
    with open(old, "rb") as x, open(new, "rb") as y:
        old_bytes, new_bytes = x.read(), y.read()
    what = "byte-identical" if old_bytes == new_bytes else f"bytes differ ({len(old_bytes):,} vs {len(new_bytes):,})"
    if same:
        counts = f"{len(a[0]):,} messages, {len(a[1])} metadata records, {len(a[2])} attachments"
        return True, f"{new}: same {counts}; {what}"
    parts = [name for name, x, y in zip(("messages", "metadata", "attachments"), a, b) if x != y]
    return False, f"{new}: DIFFERENT {', '.join(parts)} from {old}; {what}"


def main(argv):
    if len(argv) < 2 or len(argv) % 2:
        sys.exit(__doc__)
    ok = True
    for old, new in zip(argv[0::2], argv[1::2]):
        same, line = compare(old, new)
        ok &= same
        print(line)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
