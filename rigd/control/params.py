"""The one strict base of rigd's config models: the laws' gains here, the drivers' sections,
rigd's own. A key nobody knows, nan/inf anywhere, or a value of the wrong type is a config error
naming the field.

Strict, as pydantic's strict mode: a bool is not a number, a float is not an int (`tanks = 1.5`,
`tanks = true`), a string is not a number; an int is still a float (`rate_hz = 100`). Two gaps
of that mode are closed here: a Literal of ints matches True and 1.0 by equality (ExactInt), and
a tuple field would refuse the list TOML and JSON give (fields of tuples say strict=False; their
items stay strict). Strict validation is pydantic-core's own, no slower than lax (~75 us for a
whole config)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict
from pydantic_core import PydanticCustomError

from .bounds import TEXT
from ..errors import RigdError


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True,
                              str_max_length=TEXT)


def empty_list() -> list:
    """default_factory of a list field: `list` itself would cost every process ~10 ms, pydantic
    reading the builtin's signature (inspect tokenizes its text signature, once per process)."""
    return []


def _exact_int(v: Any) -> Any:
    if type(v) is not int:
        raise PydanticCustomError("int_type", "Input should be a valid integer")
    return v


ExactInt = BeforeValidator(_exact_int)
"""For Literal[1, 2] and the like: only an int (Literal alone takes True and 1.0 for 1)."""


def _text(v: str) -> str:
    if any(c < " " or c == "\x7f" for c in v):
        raise PydanticCustomError("text", "control characters (a NUL, a newline, ...) are not "
                                  "allowed here")
    return v


Text = Annotated[str, AfterValidator(_text)]
"""A path, host or name handed to the OS: no control characters (a NUL would fail the open)."""


class At(RigdError, ValueError):
    """A model validator's error about one of its fields: `path` (dotted, relative to the model)
    is where the config loader reports it, instead of at the model itself."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(message)
        self.path = tuple(path.split("."))


def ordered(model: BaseModel, lo: str, hi: str, what: str = "") -> None:
    """A model validator's check that field lo lies below field hi (either None: unbounded);
    At(hi) otherwise, its message led by `what` where given."""
    a, b = getattr(model, lo), getattr(model, hi)
    if a is not None and b is not None and a >= b:
        raise At(hi, f"{what + ': ' if what else ''}must be above {lo} ({a}), got {b}")
