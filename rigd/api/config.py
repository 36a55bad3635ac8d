"""The [api] section and the [[commands]] schedule (rigd.config.schema composes them)."""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import Field, create_model, model_validator

from rigd.control.bounds import YEAR_S
from rigd.control.params import Params

from . import methods


class ApiConfig(Params):
    """[api]: the control endpoint of the running daemon (docs/operation.md)."""

    enabled: Literal["auto"] | bool = Field(
        "auto", description="auto: on for a run paced in real time (wall or device clock, or "
        "the virtual clock at a speed > 0), off for an as-fast-as-possible simulation")
    socket: str = Field("", description="Unix socket path; empty = $RUNTIME_DIRECTORY/"
                        "rigd.sock under systemd (/run/rigd/rigd.sock, which rigd ctl finds), "
                        "else the per-run path $XDG_RUNTIME_DIR/rigd/<pid>.sock (else "
                        "/tmp/rigd-<uid>/<pid>.sock)")
    group: str = Field("", description="a group that may use the socket too (its directory "
                       "0750 and the socket 0660, both of that group); empty = the owner only "
                       "(under systemd: the runtime directory's group, if its mode lets it in)")
    tcp_port: int | None = Field(None, ge=0, le=65535, description="also listen on "
                                 "127.0.0.1:PORT (0 = any free port), token required; none = no "
                                 "TCP")
    token_file: str = Field("", description="file holding the TCP and web page token (mode "
                            "0600, at least 16 characters)")
    web_port: int | None = Field(None, ge=0, le=65535, description="serve the operator page on "
                                 "127.0.0.1:PORT (0 = any free port); none = no page (`rigd ctl "
                                 "serve` serves one from outside)")
    blend_s: float = Field(2.0, ge=0.0, le=methods.BLEND_S, description="switch_controller, "
                           "auto, resume: the offset between the applied u and the new law's "
                           "fades out over this long (0 = a hard switch; at most an hour)")
    rate_per_s: float = Field(100.0, gt=0.0, le=1e6, description="requests per second per "
                              "client, at most a million; more get an error reply (a flood is "
                              "cut off)")
    max_clients: int = Field(16, ge=1, le=256, description="connections that may talk at "
                             "once: the Unix socket's and TCP's after hello (the owner has 2 "
                             "more on the Unix socket that no one else can take)")
    max_pending: int = Field(8, ge=1, le=256, description="TCP connections that have not yet "
                             "said hello (5 s each at most): a budget of their own, so that "
                             "nobody without the token takes a slot of max_clients")
    web_max_connections: int = Field(32, ge=1, le=256, description="HTTP and WebSocket "
                                     "connections the operator page serves at once (more are "
                                     "closed at once; an idle one after 10 s)")

    @model_validator(mode="after")
    def _token(self) -> "ApiConfig":
        if self.tcp_port is not None and not self.token_file:
            raise ValueError("tcp_port needs token_file: a TCP client must present a token")
        return self

    def active(self, clock: str, speed: float) -> bool:
        if self.enabled == "auto":
            return clock != "virtual" or speed > 0.0
        return self.enabled


def _entry(name: str, model: type[Params]) -> type[Params]:
    """One [[commands]] entry form: at_s, method = name, params validated by name's model."""
    try:
        model()
        params: Any = (model, Field(default_factory=model))
    except Exception:  # noqa: BLE001 - the method has required params
        params = (model, ...)
    return create_model(f"Scheduled_{name}", __base__=Params,
                        at_s=(float, Field(ge=0.0, le=YEAR_S, description="rig time it is "
                                           "applied [s]")),
                        method=(Literal[name], ...), params=params)


ScheduledCommand = Annotated[Union[tuple(_entry(m.name, m.params) for m in
                                         methods.METHODS.values() if m.schedulable)],
                             Field(discriminator="method")]


def check_schedule(entries: list, kind: str, tables: Any, n: int) -> None:
    """Each set_gains and switch_controller entry validated by the law it will meet, walking the
    schedule in time order from the configured law: a typo at 600 s fails at load, not then.
    At names the entry and the field (commands[3].params.gains.C)."""
    from pydantic import ValidationError

    from rigd.control import controllers
    from rigd.control.params import At

    gains = {k: tables.table(k) for k in controllers.kinds()}
    for i in sorted(range(len(entries)), key=lambda i: entries[i].at_s):
        e = entries[i]
        if e.method == "switch_controller":
            kind = e.params.kind
        if e.method not in ("switch_controller", "set_gains") or not e.params.gains:
            continue
        law = controllers.law(kind)
        where: tuple = ()
        try:
            gains[kind] = g = law.gains_with(gains[kind], e.params.gains)
            if law.check is not None:
                law.check(g, n)
        except ValidationError as exc:
            first = exc.errors()[0]
            where, why = tuple(first["loc"]), methods.describe(exc).split(": ", 1)[-1]
        except At as exc:
            where, why = exc.path, str(exc)
        except ValueError as exc:
            why = str(exc)
        else:
            continue
        err = At("commands", f"{why.splitlines()[0]} (the law then: {kind})")
        err.path = ("commands", i, "params", "gains", *where)
        raise err
