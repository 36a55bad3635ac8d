"""`rigd recover BAD.mcap -o GOOD.mcap`: a valid, indexed copy of a cut-off or damaged log.

The input is read as replay reads it (rigd.logs.read: chunk CRCs, plausible records, what
fails skipped and counted), and everything that checks out is written to a new file with
chunk and message indexes and a summary, so the mcap indexed reader, Foxglove and Rerun open
it: schemas, channels, the config and events as they were, samples with the MCAP header they
were checked against (sequence, log_time and publish_time from seq, t or wall_ns, wall_ns), in
log-time order, then the metadata. A `rigd_recovered` metadata record says what the input had
lost, and so does stderr; replay of the copy reports it too.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import EXIT_OK, EXIT_USAGE


def sample_log_times(meta: dict, ts: list[float], walls: list[int]) -> list[int]:
    """Each sample's log_time as the writer set it: the wall-clock timeline (the tick's wall
    time; on the virtual clock the start epoch plus rig time), or rig time for a log written
    before it (no start_epoch_ns in its config record)."""
    epoch = meta.get("start_epoch_ns")
    if not isinstance(epoch, int):
        return [int(round(t * 1e9)) for t in ts]
    if (meta.get("config") or {}).get("loop", {}).get("clock") == "virtual":
        return [epoch + max(0, int(round(t * 1e9))) for t in ts]
    return list(walls)


def recover(src: str | Path, dst: str | Path) -> dict[str, object]:
    """Copy src's records that check out to dst; returns counts and what src had lost."""
    from mcap.writer import Writer

    from ..sinks.encoding import CDR_LE
    from .read import log_of, scan

    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise ValueError("output must differ from the input (the input is only read)")
    sc, writing = scan(src)
    log = log_of(src, sc, writing)
    losses = log.losses()
    s = log.samples
    seqs, ts, walls = s["seq"].tolist(), s["t"].tolist(), s["wall_ns"].tolist()
    raw, size = s.tobytes(), s.dtype.itemsize
    with open(dst, "xb") as out:
        w = Writer(out)
        w.start(profile="", library="rigd recover")
        sids = {sid: w.register_schema(*sc.schemas[sid]) for sid in
                {c[2] for c in sc.channels.values()} if sid in sc.schemas}
        cids = {cid: w.register_channel(topic, enc, sids.get(sid, 0), md)
                for cid, (topic, enc, sid, md) in sc.channels.items()}
        ch, i, n = cids[sc.sample_ch], 0, len(seqs)
        lts = sample_log_times(log.meta, ts, walls)

        def samples_until(log_time: float) -> None:
            nonlocal i
            while i < n and lts[i] < log_time:
                w.add_message(ch, lts[i], CDR_LE + raw[i * size:(i + 1) * size], walls[i],
                              seqs[i] & 0xFFFFFFFF)
                i += 1

        for cid, seq, log_time, pub, data in sc.messages:
            samples_until(log_time)
            w.add_message(cids[cid], log_time, data, pub, seq)
        samples_until(float("inf"))
        for name, md in sc.metadata:
            if name != "rigd_recovered":  # an earlier recovery's losses are in `losses`
                w.add_metadata(name, md)
        w.add_metadata("rigd_recovered", {
            "source": str(src), "stopped": log.truncated or "no", "losses": "; ".join(losses),
            "skipped": json.dumps(log.damage.counts())})
        w.finish()
    return {"samples": n, "messages": n + len(sc.messages), "metadata": len(sc.metadata),
            "stopped": log.truncated, "losses": losses, "skipped": log.damage.counts()}


def split_refusal(src: Path) -> str:
    """What to do with a split run's name: recover works on one file, and a crash leaves at
    most the last part unsealed (replay and identify read the parts as they are)."""
    from ..files import shown
    from .parts import files_of

    files, _ = files_of(src)
    return (f"{shown(src)}/ is a split log of {len(files)} part(s); recover one part at a time "
            f"(a crash leaves the last one unsealed): rigd recover {shown(files[-1])} -o "
            f"{files[-1].stem}-recovered.mcap")


def main(args) -> int:
    from .parts import resolve
    from .read import LogError

    try:
        src = resolve(args.log)  # runs/x.mcap logged split is the directory runs/x/
        if src.is_dir():
            print(f"rigd recover: {split_refusal(src)}", file=sys.stderr)
            return EXIT_USAGE
        r = recover(src, args.output)
    except FileExistsError:
        print(f"rigd recover: {args.output} exists; choose a new output file", file=sys.stderr)
        return EXIT_USAGE
    except (OSError, ValueError, LogError) as exc:
        print(f"rigd recover: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"rigd recover: {args.output}: {r['samples']} samples, "
          f"{r['messages'] - r['samples']} other messages and {r['metadata']} metadata "
          f"records copied", file=sys.stderr)
    for loss in r["losses"] or ["nothing was lost: every record checked out"]:
        print(f"rigd recover: {args.log}: {loss}", file=sys.stderr)
    return EXIT_OK
