"""Where a daemon's control socket lives, made safe to create, and found by a client.

Under systemd (the unit's RuntimeDirectory=rigd, which sets $RUNTIME_DIRECTORY) the socket is
the fixed path $RUNTIME_DIRECTORY/rigd.sock, i.e. /run/rigd/rigd.sock, reachable by the
directory's group (the unit's RuntimeDirectoryMode=0750: users of group rigd) or by [api] group.
Otherwise it is the per-run path $XDG_RUNTIME_DIR/rigd/<pid>.sock, or /tmp/rigd-<uid>/<pid>.sock
without a runtime dir. The directory is the owner's alone (0700; with [api] group, 0750 of that
group): an existing one that is a symlink, someone else's, or open wider is refused, not
repaired. A client looks for the service's socket first, then for its own user's daemons.
"""

from __future__ import annotations

import grp
import os
import socket
import stat
from pathlib import Path
from ..errors import EXIT_DRIVER, RigdError


QUEUE = 64  # the kernel's listen queue (asyncio sets it to ACCEPTS: set again): a burst of
# connects waits there, not refused (a Unix connect past it is EAGAIN)

TOKEN_BYTES = 4096  # a token is 16 characters or more; the hello's token field takes 4096
SUN_PATH = 108  # the bytes of a Unix socket's path (struct sockaddr_un's sun_path)


class EndpointError(RigdError):
    """The endpoint cannot be set up; the message is for the user (a config problem)."""

    exit_code = EXIT_DRIVER


def runtime_dir() -> Path:
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg and Path(xdg).is_dir():
        return Path(xdg) / "rigd"
    return Path(f"/tmp/rigd-{os.getuid()}")


def default_socket(pid: int | None = None) -> Path:
    return runtime_dir() / f"{pid or os.getpid()}.sock"


SERVICE_SOCKET = Path("/run/rigd/rigd.sock")  # the unit's RuntimeDirectory=rigd


def service_dir() -> Path | None:
    """The runtime directory systemd made for this service ($RUNTIME_DIRECTORY), if any."""
    first = os.environ.get("RUNTIME_DIRECTORY", "").split(":")[0]
    return Path(first) if first else None


def service_group(d: Path, gid: int | None) -> int | None:
    """Check systemd's runtime directory d and give the group the socket is for: [api] group
    (gid; the directory is handed to it, 0750), else the directory's own group where its mode
    lets the group in (RuntimeDirectoryMode=0750), else the owner alone."""
    try:
        st = os.lstat(d)
    except OSError as exc:
        raise EndpointError(f"api: $RUNTIME_DIRECTORY {d}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
        raise EndpointError(f"api: $RUNTIME_DIRECTORY {d} is not a directory of this user")
    if st.st_mode & 0o007:
        raise EndpointError(f"api: $RUNTIME_DIRECTORY {d} has mode "
                            f"{stat.S_IMODE(st.st_mode):04o}: others could reach the control "
                            f"socket (RuntimeDirectoryMode=0750)")
    if gid is not None:
        try:
            os.chown(d, -1, gid)
            os.chmod(d, 0o750)
        except OSError as exc:
            raise EndpointError(f"api.group: cannot hand {d} to group {gid}: "
                                f"{exc.strerror or exc}") from None
        return gid
    return st.st_gid if st.st_mode & 0o050 == 0o050 else None


def group_id(name: str) -> int:
    try:
        return grp.getgrnam(name).gr_gid
    except KeyError:
        raise EndpointError(f"api.group: no group {name!r} on this machine") from None


def private_dir(d: Path, gid: int | None) -> None:
    """Create d (mode 0700, or 0750 of group gid), or check an existing one is as safe."""
    want = 0o750 if gid is not None else 0o700
    try:
        d.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(d, want)
        if gid is not None:
            os.chown(d, -1, gid)
        os.chmod(d, want)  # mkdir's mode passes through the umask
    except FileExistsError:
        pass
    except OSError as exc:
        raise EndpointError(f"api: cannot create {d}: {exc.strerror or exc}") from None
    st = os.lstat(d)
    if not stat.S_ISDIR(st.st_mode):
        raise EndpointError(f"api: {d} is not a directory (a symlink?): refusing to put the "
                            f"control socket there")
    if st.st_uid != os.getuid():
        raise EndpointError(f"api: {d} belongs to uid {st.st_uid}, not to this user")
    open_to = st.st_mode & (0o007 if gid is not None else 0o077)
    if open_to or (gid is not None and st.st_gid != gid):
        raise EndpointError(f"api: {d} has mode {stat.S_IMODE(st.st_mode):04o} (group "
                            f"{st.st_gid}): others could reach the control socket; want "
                            f"{want:04o}{' of group %d' % gid if gid is not None else ''}")


def clear_stale(path: Path) -> None:
    """Remove a socket file nobody listens on (a daemon that was killed); refuse a live one."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise EndpointError(f"api: {path} exists and is not a socket")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(1.0)
    try:
        s.connect(str(path))
    except OSError:
        os.unlink(path)  # nobody there
        return
    finally:
        s.close()
    raise EndpointError(f"api: another daemon listens on {path}")


def listen_unix(path: Path, mode: int, gid: int | None, backlog: int) -> tuple[socket.socket, int]:
    """A socket listening at path (with mode, and group gid), and its inode. The path appears
    only once the socket listens, so a client that finds the file can connect (bind alone makes
    the file, and until listen a connect is refused). It is bound to an unpredictable hidden
    name in the same directory (reached through the directory's descriptor, so a long
    directory still fits sun_path), given its mode and group, made to listen, then linked into
    place: link, unlike rename, never replaces a socket another daemon put there meanwhile.
    The hidden name is removed whatever happens."""
    if len(os.fsencode(path)) > SUN_PATH:
        raise EndpointError(f"api: cannot listen on {path}: AF_UNIX path too long")
    clear_stale(path)
    try:
        dfd = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError as exc:
        raise EndpointError(f"api: cannot listen on {path}: {exc.strerror or exc}") from None
    import secrets  # the server's alone: a client (rigd ctl) loads no hmac, random, hashlib

    tmp = f".rigd-{secrets.token_hex(8)}.tmp"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        s.bind(f"/proc/self/fd/{dfd}/{tmp}")
        try:
            os.chmod(tmp, mode, dir_fd=dfd)
            if gid is not None:
                os.chown(tmp, -1, gid, dir_fd=dfd)
            s.listen(backlog)
            inode = os.stat(tmp, dir_fd=dfd, follow_symlinks=False).st_ino
            _link(tmp, path, dfd)
        finally:
            os.unlink(tmp, dir_fd=dfd)
    except OSError as exc:
        s.close()
        raise EndpointError(f"api: cannot listen on {path}: {exc.strerror or exc}") from None
    except BaseException:
        s.close()
        raise
    finally:
        os.close(dfd)
    return s, inode


def _link(tmp: str, path: Path, dfd: int) -> None:
    """tmp linked as path; a file that appeared there since clear_stale is judged as it was."""
    try:
        os.link(tmp, path.name, src_dir_fd=dfd, dst_dir_fd=dfd, follow_symlinks=False)
    except FileExistsError:
        clear_stale(path)  # refuses a live daemon's socket or a non-socket, removes a stale one
        os.link(tmp, path.name, src_dir_fd=dfd, dst_dir_fd=dfd, follow_symlinks=False)


def read_token(path: str, key: str = "api.token_file") -> str:
    """The token in `path`: a regular file of the owner's alone (not a FIFO, which would block
    the start, nor a device), at least 16 printable characters (it goes into a header and a
    page), at most TOKEN_BYTES. key: what named the file, for the error (rigd ctl's
    --token-file)."""
    from .. import files

    try:
        with files.opened(path, "token file", TOKEN_BYTES) as (f, st):
            data = files.read_open(f, path, "token file", TOKEN_BYTES)
        text = files.decode(data, files.shown(path)).strip()
    except files.FileError as exc:
        raise EndpointError(f"{key}: {exc}") from None
    name = files.shown(path)
    if st.st_mode & 0o077:
        raise EndpointError(f"{key}: {name} has mode {stat.S_IMODE(st.st_mode):04o}: "
                            f"others can read the token (chmod 600 {name})")
    if not text.isprintable():
        raise EndpointError(f"{key}: {name} holds a control character (a NUL, a newline "
                            f"inside, ...); a token is one line of printable text")
    if len(text) < 16:
        raise EndpointError(f"{key}: {name} holds {len(text)} character(s); a token "
                            f"needs at least 16")
    return text


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def running() -> list[Path]:
    """The sockets of this user's running daemons at the per-run paths (dead pids left out)."""
    d = runtime_dir()
    out = []
    try:
        entries = sorted(d.glob("*.sock"))
    except OSError:
        return []
    for p in entries:
        if p.stem.isdigit() and _alive(int(p.stem)):
            out.append(p)
    return out


def _service_socket() -> Path | None:
    """The service's socket if it is there; EndpointError if it is there but not ours to use."""
    try:
        return SERVICE_SOCKET if stat.S_ISSOCK(os.stat(SERVICE_SOCKET).st_mode) else None
    except FileNotFoundError:
        return None
    except PermissionError:
        raise EndpointError(f"the rigd service's socket {SERVICE_SOCKET} is not open to this "
                            f"user: ask to be added to its group (usermod -aG rigd "
                            f"{_user()}), or give --socket") from None
    except OSError:
        return None


def _user() -> str:
    import pwd

    try:
        return pwd.getpwuid(os.getuid()).pw_name
    except KeyError:
        return str(os.getuid())


def find(pid: int | None = None) -> Path:
    """The socket of daemon `pid`, else the service's, else of this user's only running daemon;
    EndpointError otherwise."""
    if pid is None and (service := _service_socket()) is not None:
        return service
    if pid is not None:
        p = default_socket(pid)
        if not p.exists():
            raise EndpointError(f"no control socket for pid {pid} at {p}")
        return p
    found = running()
    if not found:
        raise EndpointError(f"no running rigd daemon found (no live socket in {runtime_dir()}); "
                            f"start one, or give --socket")
    if len(found) > 1:
        raise EndpointError("several rigd daemons are running; pick one with --pid:\n"
                            + "\n".join(describe(int(p.stem), p) for p in found))
    return found[0]


def describe(pid: int, sock: Path) -> str:
    """One line naming a daemon so a user can tell it from the others: its pid, config, log
    and start time (from /proc, and the log from its own status: a daemon that does not
    answer within 5 s is said to be so)."""
    from .client import Client

    try:
        with Client(sock, timeout_s=5.0) as c:
            log = c.call("status")["log"] or "(none)"
    except Exception:  # noqa: BLE001 - a listing line, not the command: any failure is said
        log = "(not answering)"
    return f"  --pid {pid}: config {_config_of(pid)}, log {log}, started {_started(pid)}"


def _config_of(pid: int) -> str:
    """The --config a process was started with, resolved against its working directory."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
        cwd = os.readlink(f"/proc/{pid}/cwd")
    except OSError:
        return "?"
    for i, a in enumerate(argv):
        if a == "--config" and i + 1 < len(argv):
            return str(Path(cwd, argv[i + 1]))
        if a.startswith("--config="):
            return str(Path(cwd, a.split("=", 1)[1]))
    return "(default config)"


def _started(pid: int) -> str:
    """When the process started, local time (/proc/<pid>/stat's starttime after boot)."""
    import time

    try:
        ticks = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19])
        boot = next(int(x.split()[1]) for x in Path("/proc/stat").read_text().splitlines()
                    if x.startswith("btime "))
    except (OSError, ValueError, IndexError, StopIteration):
        return "?"
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(boot + ticks /
                                                             os.sysconf("SC_CLK_TCK")))


def listen_loopback(port: int) -> socket.socket:
    """A TCP listener on 127.0.0.1:port (0: any free port); EndpointError if it cannot be."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind(("127.0.0.1", port))  # loopback only: no setting widens it
    except OSError as exc:
        s.close()
        raise EndpointError(f"api: cannot listen on 127.0.0.1:{port}: {exc.strerror}") from None
    s.listen(QUEUE)
    s.setblocking(False)
    return s
