"""JSON-RPC 2.0 (jsonrpc.org/specification), one request (or batch) per line, UTF-8.

Strict where the spec leaves room: a line over MAX_LINE bytes is refused and the connection cut;
NaN and Infinity are not JSON; params go by name (an object). Replies and notifications are one
line each, NaN sent as null.
"""

from __future__ import annotations

import json
import math
from typing import Any
from ..errors import RigdError

MAX_LINE = 64 * 1024  # bytes of one request line, its newline excluded
MAX_REPLY = 64 * MAX_LINE  # what a client of the daemon reads as one reply line, at most
MAX_BATCH = 32

PARSE_ERROR, INVALID_REQUEST, METHOD_NOT_FOUND, INVALID_PARAMS, INTERNAL_ERROR = (
    -32700, -32600, -32601, -32602, -32603)
# server errors (the spec's -32000..-32099)
REFUSED = -32000  # valid, but the daemon's state refuses it now (resume when not held)
BUSY = -32001  # too many requests: this client's rate, or the command queue is full
TOO_LARGE = -32002  # a line over MAX_LINE: the connection is cut
UNAUTHORIZED = -32003  # TCP or web without the token (hello first)
TIMEOUT = -32004  # the loop did not take the command in time; it is dropped, not applied


class RpcError(RigdError):
    def __init__(self, code: int, message: str, data: Any = None, id: Any = None) -> None:
        super().__init__(message)
        self.code, self.message, self.data, self.id = code, message, data, id


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def decode(line: bytes) -> Any:
    """One line as a JSON value; RpcError(PARSE_ERROR) for anything else."""
    try:
        return json.loads(line.decode("utf-8"), parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError and JSONDecodeError too
        raise RpcError(PARSE_ERROR, f"parse error: {str(exc)[:200]}") from None


def reply(line: bytes) -> Any:
    """A line the daemon sent, as a client reads it: a JSON value, or a ConnectionError (the
    peer is not speaking JSON-RPC), never the RpcError a request gets."""
    try:
        return decode(line)
    except RpcError:
        raise ConnectionError(f"the daemon's reply is not JSON: {line[:80]!r}") from None


def request(obj: Any) -> tuple[Any, str, Any, bool]:
    """(id, method, params, is_notification) of one request object; RpcError otherwise."""
    if not isinstance(obj, dict):
        raise RpcError(INVALID_REQUEST, "invalid request: expected an object")
    has_id = "id" in obj
    rid = obj.get("id")
    if has_id and not (rid is None or isinstance(rid, str)
                       or (isinstance(rid, (int, float)) and not isinstance(rid, bool))):
        raise RpcError(INVALID_REQUEST, "invalid request: id must be a string, a number or null")
    if isinstance(rid, str) and len(rid) > 200:
        raise RpcError(INVALID_REQUEST, "invalid request: id longer than 200 characters")
    err_id = rid if has_id else None
    if obj.get("jsonrpc") != "2.0":
        raise RpcError(INVALID_REQUEST, 'invalid request: "jsonrpc" must be "2.0"', id=err_id)
    extra = set(obj) - {"jsonrpc", "method", "params", "id"}
    if extra:
        raise RpcError(INVALID_REQUEST, f"invalid request: unknown member(s) {sorted(extra)}",
                       id=err_id)
    method = obj.get("method")
    if not isinstance(method, str):
        raise RpcError(INVALID_REQUEST, 'invalid request: "method" must be a string', id=err_id)
    params = obj.get("params")
    if "params" in obj and not isinstance(params, dict):
        raise RpcError(INVALID_PARAMS, f"{method[:100]}: params must be an object (by name)",
                       [{"field": "params", "message": "not an object"}], id=err_id)
    return rid, method, params, not has_id


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def line(obj: Any) -> bytes:
    """One JSON line (NaN and infinities as null)."""
    try:
        text = json.dumps(obj, allow_nan=False, separators=(",", ":"))
    except ValueError:
        text = json.dumps(_clean(obj), allow_nan=False, separators=(",", ":"))
    return text.encode() + b"\n"


def result(rid: Any, value: Any) -> dict:
    return {"jsonrpc": "2.0", "id": rid, "result": value}


def error(rid: Any, code: int, message: str, data: Any = None) -> dict:
    err: dict[str, Any] = {"code": code, "message": message}
    if data is not None:
        err["data"] = data
    return {"jsonrpc": "2.0", "id": rid, "error": err}


def notification(method: str, params: Any) -> dict:
    return {"jsonrpc": "2.0", "method": method, "params": params}
