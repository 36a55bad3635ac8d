"""`rigd recover BAD.mcap -o GOOD.mcap`: a valid, indexed copy of a cut-off log.

Every complete record is copied in file order (schemas, channels, messages, metadata) into a
new file with chunk and message indexes and a summary, so the mcap indexed reader, Foxglove
and Rerun open it; a `rigd_recovered` metadata record says what was cut off.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import EXIT_OK, EXIT_USAGE


def recover(src: str | Path, dst: str | Path) -> dict[str, object]:
    """Copy src's readable records to dst; returns counts and where reading stopped."""
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer

    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ValueError("output must differ from the input (the input is only read)")
    with open(src, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise ValueError(f"{src}: not an MCAP file (bad magic)")
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    counts = {"messages": 0, "metadata": 0}
    stopped = None
    with open(src, "rb") as f, open(dst, "xb") as out:
        w = Writer(out)
        w.start(profile="", library="rigd recover")
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Schema) and rec.id not in schema_map:
                    schema_map[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channel_map:
                    channel_map[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schema_map.get(rec.schema_id, 0),
                        dict(rec.metadata))
                elif isinstance(rec, Message) and rec.channel_id in channel_map:
                    w.add_message(channel_map[rec.channel_id], rec.log_time, rec.data,
                                  rec.publish_time, rec.sequence)
                    counts["messages"] += 1
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, dict(rec.metadata))
                    counts["metadata"] += 1
        except Exception as exc:  # noqa: BLE001 - the cut-off record ends the copy
            stopped = f"input ends inside a record at byte {f.tell()} ({type(exc).__name__})"
        w.add_metadata("rigd_recovered", {"source": str(src), "stopped": stopped or "no"})
        w.finish()
    return {**counts, "stopped": stopped}


def main(args) -> int:
    try:
        r = recover(args.log, args.output)
    except FileExistsError:
        print(f"rigd recover: {args.output} exists; choose a new output file", file=sys.stderr)
        return EXIT_USAGE
    except (OSError, ValueError) as exc:
        print(f"rigd recover: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"rigd recover: {args.output}: {r['messages']} messages, {r['metadata']} metadata "
          f"records copied; {r['stopped'] or 'input was complete'}", file=sys.stderr)
    return EXIT_OK
