"""A request's params validated by a method's model, and a refusal (Invalid) in the config
loader's wording, naming the field. Light on purpose: the API gateway process (gateway_main)
checks each TCP client's hello with it, and hello's model (Hello, here too), without importing
the other methods' models, which import every law (~0.2 s of the gateway's start-up)."""

from __future__ import annotations

from typing import Any

from pydantic import Field, ValidationError

from rigd.control.params import Params
from ..errors import RigdError


class Hello(Params):
    client: str = Field("", max_length=100, description="the client's name, for the log")
    token: str = Field("", max_length=4096, description="TCP and web: the endpoint's token")


class Invalid(RigdError):
    """A request that is refused: the message names the method and the field."""

    def __init__(self, message: str, fields: list[dict] | None = None) -> None:
        super().__init__(message)
        self.fields = fields or []


def describe(err: Exception) -> str:
    """A ValidationError in the config loader's wording (field: message (got input)), one
    per line; another error's own message."""
    if not isinstance(err, ValidationError):
        return str(err)
    from rigd.config.messages import format_validation

    return format_validation(err, "\0", {}).replace("\0: ", "")


def fields_of(err: ValidationError, prefix: tuple = ()) -> list[dict]:
    """The failing fields of err as [{field, message}], for a client to point at."""
    return [{"field": ".".join(str(p) for p in (*prefix, *e["loc"])), "message": e["msg"]}
            for e in err.errors()]


class _Prefixed:
    """A ValidationError seen from an outer model: every location under `prefix`."""

    def __init__(self, err: ValidationError, prefix: tuple) -> None:
        self._err, self._prefix = err, prefix

    def errors(self) -> list[dict]:
        return [{**e, "loc": (*self._prefix, *e["loc"])} for e in self._err.errors()]


def invalid(method: str, err: Exception, raw: Any, prefix: tuple = ()) -> Invalid:
    """Invalid for a failed validation of `raw` (the params, or the part of them at prefix)."""
    if not isinstance(err, ValidationError):  # a law's check: At names its field
        where = ".".join((*prefix, *(str(p) for p in getattr(err, "path", ()))))
        return Invalid(f"{method}: {where + ': ' if where else ''}{err}",
                       [{"field": where, "message": str(err)}])
    from rigd.config.messages import format_validation

    outer: Any = raw
    for p in reversed(prefix):
        outer = {p: outer}
    text = format_validation(_Prefixed(err, prefix), method, outer if isinstance(outer, dict)
                             else {})
    return Invalid(text, fields_of(err, prefix))


def validate(name: str, model: type[Params], params: Any) -> Params:
    """params (a JSON object, or absent) validated by `model`, method `name`'s; Invalid names
    the field."""
    if params is None:
        params = {}
    if not isinstance(params, dict):
        raise Invalid(f"{name}: params must be an object (by name), got "
                      f"{type(params).__name__}", [{"field": "params", "message": "not an "
                                                    "object"}])
    try:
        return model.model_validate(params)
    except ValidationError as exc:
        raise invalid(name, exc, params) from None
