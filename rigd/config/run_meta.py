"""The [run] config section: who ran what on which rig and why, stored in the log with the rest
of the resolved config, so `rigd replay`, `rigd runs`, the API's status and the page can say it.

Every field is optional and bounded, and holds printable text only: no control or format
character (a newline, ESC, a bidi override), so a note can neither forge a line of a summary nor
drive a terminal. HTML is text like any other; each place that shows it escapes it (the page
sets textContent, never HTML).
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import AfterValidator, Field
from pydantic_core import PydanticCustomError

from rigd.control.params import Params, empty_list


NAME_CHARS = 100  # operator, rig
PURPOSE_CHARS = 500
NOTE_CHARS = 2000  # as the API's mark
TAG_CHARS = 40
TAGS = 32


def _printable(v: str) -> str:
    bad = next((c for c in v if not c.isprintable()), None)
    if bad is not None:
        raise PydanticCustomError("text", "holds {char} at {at}: only printable text (no "
                                  "control or format characters, no newline)",
                                  {"char": repr(bad), "at": v.index(bad)})
    return v


def _tag(v: str) -> str:
    if not v.strip() or v != v.strip() or "," in v:
        raise PydanticCustomError("tag", "a tag is a non-empty word or phrase without a comma "
                                  "or spaces at its ends")
    return v


Printable = Annotated[str, AfterValidator(_printable)]
TagText = Annotated[str, Field(min_length=1, max_length=TAG_CHARS), AfterValidator(_printable),
                AfterValidator(_tag)]


class RunMeta(Params):
    """[run]: experiment metadata. CLI: --note TEXT is run.note."""

    operator: Printable = Field("", max_length=NAME_CHARS, description="who runs it")
    rig: Printable = Field("", max_length=NAME_CHARS, description="which rig (a name or an "
                           "inventory number)")
    purpose: Printable = Field("", max_length=PURPOSE_CHARS, description="why: the experiment")
    tags: list[TagText] = Field(default_factory=empty_list, max_length=TAGS, description="words to "
                            "find the run by (`rigd runs --tag`)")
    note: Printable = Field("", max_length=NOTE_CHARS, description="free text (`--note`)")

    def shown(self) -> dict[str, Any]:
        """The fields that are set (the summary's `run`; empty: nothing to say)."""
        return {k: v for k, v in self.model_dump().items() if v}


def line(meta: dict[str, Any]) -> str:
    """`run: operator X, rig Y, purpose Z, tags a,b; note ...`, '' when nothing is set. From a
    plain dict (a log's stored table may be anything: each value is text here, the caller
    shows() the line)."""
    def text(v: Any) -> str:
        return ",".join(map(str, v)) if isinstance(v, list) else str(v)

    head = ", ".join(f"{k} {text(meta[k])}" for k in ("operator", "rig", "purpose", "tags")
                     if meta.get(k))
    note = meta.get("note")
    if not head and not note:
        return ""
    return "run: " + "; ".join(x for x in (head, note and f"note {text(note)}") if x)
