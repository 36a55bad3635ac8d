"""`rigd ctl`: talk to a running daemon through its control endpoint (docs/operation.md).

Exit codes: 0 done; 2 the daemon refused the request (invalid params, or not now: the message
says which field or why) or a usage error; 3 no daemon reachable (no socket, connection lost);
1 anything else (busy, timed out, internal).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from ..console import shown, shown_lines
from ..errors import EXIT_DRIVER, EXIT_ERROR, EXIT_OK, EXIT_USAGE


def register(sub) -> None:
    c = sub.add_parser("ctl", help="control a running daemon (status, watch, ref, gains, "
                       "switch, manual, auto, hold, resume, stop, mark, serve)")
    _common(c, True)
    add = _with_common(c.add_subparsers(dest="ctl_command", metavar="COMMAND", required=True))
    add("status", help="state, phase, law, gains, references, last sample, loop")
    add("summary", help="the run summary so far")
    w = add("watch", help="a live one-line view: phase, levels, commands, lateness")
    w.add_argument("--rate", type=float, default=5.0, metavar="HZ", help="updates per second")
    w.add_argument("--count", type=int, default=0, metavar="N", help="stop after N updates "
                   "(default: until the daemon stops or Ctrl-C)")
    r = add("ref", help="set a tank's reference: a number or a signal spec")
    r.add_argument("tank", type=int)
    r.add_argument("signal", help='a number, or a TOML inline table, e.g. '
                   '\'{kind="sine", offset=10, amplitude=2, omega=0.1}\'')
    r.add_argument("--at", type=float, metavar="S", help="at rig time S (default: now)")
    r.add_argument("--rate", type=float, metavar="CM_S", help="move there at most this fast")
    r.add_argument("--relative", action="store_true", help="the signal's time starts at the "
                   "change")
    g = add("gains", help="set gains of the active law: KEY=VALUE ...")
    g.add_argument("assign", nargs="*", metavar="KEY=VALUE")
    g.add_argument("--reset", action="store_true", help="reset its adaptive state too")
    sw = add("switch", help="switch to another law, bumpless (blended)")
    sw.add_argument("kind")
    sw.add_argument("assign", nargs="*", metavar="KEY=VALUE", help="gains of the new law")
    sw.add_argument("--blend", type=float, metavar="S", help="blend time (default [api] "
                    "blend_s)")
    sw.add_argument("--reset", action="store_true", help="its adaptive state afresh")
    m = add("manual", help="operator pump voltages (the supervisor stays on)")
    m.add_argument("u", nargs="+", metavar="V", help="a voltage (or signal spec) for every "
                   "pump, or one per pump; outside the pump range it is clamped, and said")
    add("auto", help="back to closed loop from manual")
    for name, text in (("hold", "pumps to 0 V, the law paused, until resume"),
                       ("stop", "stop the daemon cleanly (as SIGTERM)")):
        h = add(name, help=text)
        h.add_argument("--reason", default="", help="said in the log")
    add("resume", help="back from hold once the supervisor runs")
    mk = add("mark", help="write a note into the log")
    mk.add_argument("note", nargs="+")
    sv = add("serve", help="serve the operator page on 127.0.0.1")
    sv.add_argument("--port", type=int, default=8765, help="TCP port (0: any free one)")
    c.set_defaults(func=main)


COMMON_DEFAULTS: dict[str, Any] = {"socket": None, "pid": None, "tcp": None,
                                   "token_file": None, "json": False, "timeout": 10.0}


def _common(p, defaults: bool) -> None:
    """The options every `rigd ctl` command takes, before or after the command's name: on
    `ctl` itself with their defaults, on each command with none (argparse.SUPPRESS), so a
    command's parser sets only what was given after it."""
    def d(key: str) -> Any:
        return COMMON_DEFAULTS[key] if defaults else argparse.SUPPRESS

    p.add_argument("--socket", metavar="PATH", default=d("socket"), help="the daemon's "
                   "control socket (default: the service's, else the only running daemon's)")
    p.add_argument("--pid", type=int, default=d("pid"), help="the daemon with this pid (its "
                   "per-run socket)")
    p.add_argument("--tcp", type=int, metavar="PORT", default=d("tcp"), help="connect to "
                   "127.0.0.1:PORT instead ([api] tcp_port); needs --token-file")
    p.add_argument("--token-file", metavar="FILE", default=d("token_file"),
                   help="the token for --tcp")
    p.add_argument("--json", action="store_true", default=d("json"),
                   help="print the daemon's reply as JSON")
    p.add_argument("--timeout", type=float, metavar="S", default=d("timeout"),
                   help="give up on a reply after S seconds (default 10)")


def _with_common(subparsers):
    """subparsers.add_parser, giving each command the common options too (_common)."""
    def add(*args, **kw):
        p = subparsers.add_parser(*args, **kw)
        _common(p, False)
        return p
    return add


def _value(text: str) -> Any:
    """A TOML value (number, string, array, inline table), else the text as a string;
    ValueError for one nested deeper than a request may be (rigd.files.MAX_DEPTH)."""
    import tomllib  # here: a command without a value (status, stop) loads no TOML parser

    from ..files import MAX_DEPTH, FileError, check_depth

    try:
        value = tomllib.loads(f"v = {text}")["v"]
        check_depth(value, "the value")
    except tomllib.TOMLDecodeError:
        return text
    except (RecursionError, FileError):  # deeper than Python's stack, or than a request may be
        raise ValueError(f"{text[:20]}...: nested deeper than {MAX_DEPTH} arrays or "
                         f"tables") from None
    return value


def _assign(items: list[str]) -> dict[str, Any]:
    out = {}
    for a in items:
        key, sep, val = a.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{a!r}: expected KEY=VALUE, e.g. C=30.5")
        out[key.strip()] = _value(val.strip())
    return out


def request(args) -> tuple[str, dict]:
    """The (method, params) a command line asks for."""
    cmd = args.ctl_command
    if cmd == "ref":
        p: dict[str, Any] = {"tank": args.tank, "signal": _value(args.signal)}
        if args.at is not None:
            p["at_s"] = args.at
        if args.rate is not None:
            p["rate_cm_s"] = args.rate
        if args.relative:
            p["relative"] = True
        return "set_reference", p
    if cmd == "gains":
        return "set_gains", {"gains": _assign(args.assign), "reset": args.reset}
    if cmd == "switch":
        p = {"kind": args.kind, "gains": _assign(args.assign), "reset": args.reset}
        if args.blend is not None:
            p["blend_s"] = args.blend
        return "switch_controller", p
    if cmd == "manual":
        return "manual", {"u": [_value(v) for v in args.u]}
    if cmd in ("hold", "stop"):
        return cmd, {"reason": args.reason} if args.reason else {}
    if cmd == "mark":
        return "mark", {"note": " ".join(args.note)}
    return cmd, {}


def connect(args):
    from ..api.client import Client
    from ..api.paths import EndpointError, find, read_token

    if args.tcp is not None:
        if not args.token_file:
            raise ValueError("--tcp needs --token-file")
        try:  # a token file that is not one is bad input, not a link fault
            token = read_token(args.token_file, "--token-file")
        except EndpointError as exc:
            raise ValueError(str(exc)) from None
        return Client(tcp=("127.0.0.1", args.tcp), token=token, timeout_s=args.timeout)
    path = args.socket or find(args.pid)
    return Client(path, timeout_s=args.timeout)


def main(args) -> int:
    from ..api.client import RpcFailed
    from ..api.paths import EndpointError
    from ..api.protocol import INVALID_PARAMS, METHOD_NOT_FOUND, REFUSED

    try:
        if args.ctl_command == "serve":
            from ..api.server import need_web

            need_web()
            from ..api.web.app import serve

            return serve(args)
        method, params = request(args)
        with connect(args) as client:
            if args.ctl_command == "watch":
                return watch(client, args)
            result = client.call(method, params)
    except ValueError as exc:
        print(shown(f"rigd ctl: {exc}"), file=sys.stderr)
        return EXIT_USAGE
    except RpcFailed as exc:
        print(shown_lines(f"rigd ctl: {exc.message}"), file=sys.stderr)
        if args.json and exc.data is not None:
            print(json.dumps({"error": {"code": exc.code, "message": exc.message,
                                        "data": exc.data}}))
        return EXIT_USAGE if exc.code in (INVALID_PARAMS, REFUSED, METHOD_NOT_FOUND) \
            else EXIT_ERROR
    except BrokenPipeError:
        raise  # our stdout's reader left (`| head`), not the daemon: rigd.cli ends quietly
    except (EndpointError, OSError, ConnectionError) as exc:
        print(shown_lines(f"rigd ctl: {exc}"), file=sys.stderr)
        return EXIT_DRIVER
    except KeyboardInterrupt:
        return EXIT_OK
    print(json.dumps(result) if args.json else shown_lines(render(args.ctl_command, result)))
    return EXIT_OK


def render(cmd: str, r: Any) -> str:
    if cmd == "status":
        return render_status(r)
    if cmd == "summary":
        from ..summary import render as table

        for t in r["tanks"]:  # JSON's null is the summary's NaN (a window not yet reached)
            t.update({k: math.nan for k, v in t.items() if v is None})
        return table(r)
    if cmd == "manual":
        return render_manual(r)
    return f"ok at t = {r.get('t', 0.0):.3f} s: " + ", ".join(
        f"{k} {_figure(v, k)}" for k, v in r.items() if k != "t")


def _figure(v: Any, key: str = "") -> str:
    """A reply's value for a reader: times (t, *_s) to the millisecond, other floats to 6
    significant digits (the JSON reply, --json, keeps every digit)."""
    if isinstance(v, float):
        return f"{v:.3f}" if key == "t" or key.endswith("_s") else f"{v:.6g}"
    if isinstance(v, list):
        return "[" + ", ".join(_figure(x, key) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_figure(x, k)}" for k, x in v.items()) + "}"
    return v if isinstance(v, str) else json.dumps(v)


def render_manual(r: dict) -> str:
    """manual's reply: the mode, what each pump gets, and each value clamped to the range."""
    u = ", ".join(f"u{i} {_figure(v)}{' V' if isinstance(v, float) else ''}"
                  for i, v in enumerate(r["u"], 1))
    line = f"ok at t = {r['t']:.3f} s: mode {r['mode']}"
    if r.get("after_resume"):
        line += " (manual after resume)"
    line += f", {u}"
    for k in r.get("clamped", []):
        lo, hi = k["range"]
        line += (f"; pump {k['pump']} clamped: asked {_figure(k['asked'])} V, gets "
                 f"{_figure(k['applied'])} V (the pump range {lo:g} to {hi:g} V)")
    return line


def _f(v: Any, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def phase_words(st: dict) -> str:
    """What acts on the pumps: "open loop until 40 s, then ablsmc", "closed loop, pi",
    "manual (ablsmc on auto)", "hold (ablsmc on resume)"."""
    p = st.get("phase") or {"name": "closed_loop" if st["mode"] == "auto" else st["mode"],
                            "until_s": None, "law": st["controller"]["kind"]}
    law = p["law"]
    if p["name"] == "open_loop":
        return (f"open loop until {p['until_s']:g} s, then {law}" if p["until_s"] is not None
                else f"open loop ({law} once closed)")
    if p["name"] == "closed_loop":
        return f"closed loop, {law}"
    return f"{p['name']} ({law} on {'auto' if p['name'] == 'manual' else 'resume'})"


def render_status(s: dict) -> str:
    from ..config.run_meta import line as run_line

    c, lp, sup = s["controller"], s["loop"], s["supervisor"]
    lines = [f"rigd {s['state']}, t = {s['t']:.2f} s, {lp['rate_hz']:g} Hz {lp['clock']} clock",
             *filter(None, [run_line(s.get("run") or {})]),  # [run], when any is set
             f"phase: {phase_words(s)}",
             f"law {c['kind']}{' (blending)' if c['blending'] else ''}"
             f"{'' if c['active'] else ' (not acting yet)'}: "
             + ", ".join(f"{k}={_figure(v, k)}" for k, v in c["gains"].items()
                         if v is not None),
             "  state: " + (", ".join(f"{k}={_figure(v, k)}" for k, v in c["state"].items())
                            or "none")]
    for r in s["references"]:
        ramp = ""
        if r.get("rate_cm_s") is not None:
            ramp = (f" at <= {r['rate_cm_s']:g} cm/s" + (" (held: the ramp starts when the "
                    "loop closes)" if "ramp_from_s" in r and r["ramp_from_s"] is None else ""))
        lines.append(f"reference tank {r['tank']}: {json.dumps(r['signal'])}{ramp}")
    smp = s["sample"]
    if smp:
        n = len(s["references"])
        lines.append("levels " + "  ".join(
            f"y{i} {_f(smp.get(f'y{i}'))}/{_f(smp.get(f'yr{i}'))} cm  u{i} {_f(smp.get(f'u{i}'))} V"
            for i in range(1, n + 1)))
    lines.append(f"supervisor: {sup['state']}{' (' + sup['cause'] + ')' if sup['cause'] else ''}"
                 if sup else "supervisor: off")
    lat = lp["lateness_us"]
    lines.append(f"loop: {lp['ticks']} ticks, {lp['late_ticks']} late, lateness p50/p99/max "
                 f"{lat['p50']:.0f}/{lat['p99']:.0f}/{lat['max']:.0f} us")
    cm = s["commands"]
    lost = s.get("log_dropped") or {}
    lost = (f" ({lost['samples']} samples and {lost['events']} events dropped: its queue was "
            f"full)" if lost.get("samples") or lost.get("events") else "")
    lines.append(f"commands: {cm['applied']} applied, {cm['rejected']} rejected; log "
                 f"{s['log'] or '(none)'}{lost}")
    if s.get("page"):
        lines.append(f"operator page: {s['page']}")
    return "\n".join(lines)


def watch_line(smp: dict, st: dict, n: int) -> str:
    """The watch view: the phase, levels against references, pump commands, lateness."""
    p = st.get("phase") or {}
    if p.get("name") == "open_loop" and smp.get("closed_loop"):  # closed since that status
        st = {**st, "phase": {**p, "name": "closed_loop"}}
    parts = [f"t {smp['t']:8.2f} s", f"{phase_words(st):34s}"]
    for i in range(1, n + 1):
        parts.append(f"y{i} {_f(smp.get(f'y{i}')):>6}/{_f(smp.get(f'yr{i}')):<6}"
                     f" u{i} {_f(smp.get(f'u{i}')):>5} V")
    sup = st["supervisor"]
    parts.append(f"sup {sup['state'] if sup else 'off'}")
    parts.append(f"late {smp['lateness_us']:6.0f} us (p99 "
                 f"{st['loop']['lateness_us']['p99']:.0f})")
    return " | ".join(parts)


def watch(client, args) -> int:
    if not 0 < args.rate <= 100:
        raise ValueError("--rate: between 0 and 100 updates per second")
    st = client.call("status")
    n = len(st["references"])
    client.call("subscribe", {"rate_hz": args.rate})
    tty = sys.stdout.isatty()
    updates, next_status = 0, time.monotonic() + 1.0
    try:
        for msg in client.notifications():
            if msg["method"] == "event":
                e = msg["params"]
                print(("\r\033[K" if tty else "") + shown(f"[{e['t']:8.2f} s] {e['severity']} "
                                                         f"{e['code']}: {e['message']}"),
                      flush=True)
                continue
            if time.monotonic() >= next_status:
                st, next_status = client.call("status"), time.monotonic() + 1.0
            text = shown(watch_line(msg["params"], st, n))
            if args.json:
                print(json.dumps(msg["params"]), flush=True)
            elif tty:
                print("\r\033[K" + text, end="", flush=True)
            else:
                print(text, flush=True)
            updates += 1
            if args.count and updates >= args.count:
                break
    except BrokenPipeError:
        raise  # our stdout's reader left (`| head`): rigd.cli ends quietly
    except ConnectionError:
        if tty:
            print()
        print("rigd ctl: the daemon closed the connection (stopped)", file=sys.stderr)
        return EXIT_OK
    if tty:
        print()
    return EXIT_OK
