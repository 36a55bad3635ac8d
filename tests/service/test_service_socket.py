"""The service as the unit runs it, reached as a lab reaches it: the daemon as a dedicated user
(uid 65534) with systemd's runtime directory (/run/rigd, 0750, the service's group) and a
private /tmp; `rigd ctl status` with no option from a user in that group, refused to a user
outside it; the page of `rigd ctl serve` reaches the daemon and follows it across a restart.

It runs in a mount namespace of its own (`unshare --mount`, as root) with tmpfs on /run and /tmp,
so /run/rigd/rigd.sock is the real fixed path and nothing of the machine's is touched. The
users are bare numeric ids (setpriv): none needs to exist in /etc/passwd."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SERVICE, GROUP, MEMBER, STRANGER = 65534, 65533, 65532, 65531

# Runs inside the namespace as root; prints one JSON object of what each user saw.
SCRIPT = textwrap.dedent(r"""
    import http.cookiejar, json, os, re, subprocess, sys, time, urllib.request
    rigd, root, SERVICE, GROUP, MEMBER, STRANGER = sys.argv[1:2] + [sys.argv[2]] + [
        int(a) for a in sys.argv[3:]]
    for d in ("/run", "/tmp"):
        subprocess.run(["mount", "-t", "tmpfs", "-o", "mode=1777", "tmpfs", d], check=True)
    os.mkdir("/run/rigd", 0o750)
    os.chown("/run/rigd", SERVICE, GROUP)
    os.chmod("/run/rigd", 0o750)
    os.mkdir("/run/state", 0o750)
    os.chown("/run/state", SERVICE, GROUP)

    def as_user(uid, gid, groups, *cmd, **kw):
        g = ["--groups", ",".join(map(str, groups))] if groups else ["--clear-groups"]
        return ["setpriv", "--reuid", str(uid), "--regid", str(gid), *g, *cmd]

    env = dict(os.environ, RUNTIME_DIRECTORY="/run/rigd", HOME="/run/state")
    env.pop("XDG_RUNTIME_DIR", None)

    def daemon():
        return subprocess.Popen(as_user(SERVICE, GROUP, [], rigd, "--config",
                                        f"{root}/config/sim.toml", "--set", "loop.clock=wall",
                                        "--duration", "120", "--no-log"),
                                cwd="/run/state", env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)

    def up(p):
        for _ in range(400):
            if os.path.exists("/run/rigd/rigd.sock"):
                return True
            if p.poll() is not None:
                return False
            time.sleep(0.05)
        return False

    def ctl(uid, gid, groups, *args):
        p = subprocess.run(as_user(uid, gid, groups, rigd, "ctl", *args), cwd="/tmp",
                           env=env, capture_output=True, text=True, timeout=30)
        return {"rc": p.returncode, "out": p.stdout, "err": p.stderr}

    out = {}
    d = daemon()
    assert up(d), d.stderr.read() if d.poll() is not None else "no socket in 20 s"
    st = os.stat("/run/rigd/rigd.sock")
    out["socket"] = {"mode": st.st_mode & 0o777, "uid": st.st_uid, "gid": st.st_gid}
    out["member"] = ctl(MEMBER, MEMBER, [GROUP], "--json", "status")
    out["stranger"] = ctl(STRANGER, STRANGER, [], "status")
    serve = subprocess.Popen(as_user(MEMBER, MEMBER, [GROUP], rigd, "ctl", "serve", "--port",
                                     "0"), cwd="/tmp", env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    url = re.search(r"(http://127\.0\.0\.1:\d+)/\?token=(\S+)", serve.stdout.readline())
    base, token = url.group(1), url.group(2)
    jar = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(
        http.cookiejar.CookieJar()))
    jar.open(f"{base}/?token={token}", timeout=10).read()

    def page_status():
        req = urllib.request.Request(f"{base}/rpc", data=json.dumps(
            {"method": "status"}).encode(), headers={"Content-Type": "application/json",
                                                     "Origin": base})
        try:
            return json.loads(jar.open(req, timeout=15).read())
        except urllib.error.HTTPError as exc:
            return json.loads(exc.read())

    out["page_before"] = page_status()
    out["stop"] = ctl(MEMBER, MEMBER, [GROUP], "stop")
    d.wait(timeout=30)
    out["page_down"] = page_status()
    d = daemon()  # the service restarted
    assert up(d), d.stderr.read() if d.poll() is not None else "no socket after the restart"
    out["page_after"] = page_status()
    out["stop2"] = ctl(MEMBER, MEMBER, [GROUP], "stop")
    out["daemon_rc"] = d.wait(timeout=30)
    out["daemon_err"] = d.stderr.read()
    serve.terminate()
    serve.wait(timeout=10)
    print(json.dumps(out))
""")


def test_the_service_socket_serves_its_group_refuses_others_and_the_page_follows_restarts():
    if os.geteuid() != 0:
        pytest.skip("a mount namespace and other uids need root")
    if shutil.which("unshare") is None or shutil.which("setpriv") is None:
        pytest.fail("unshare and setpriv (util-linux) are needed")
    pytest.importorskip("aiohttp")
    rigd = str(Path(sys.executable).with_name("rigd"))
    p = subprocess.run(["unshare", "--mount", "--propagation", "private", sys.executable, "-c",
                        SCRIPT, rigd, str(ROOT), *map(str, (SERVICE, GROUP, MEMBER, STRANGER))],
                       capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.splitlines()[-1])
    assert out["socket"] == {"mode": 0o660, "uid": SERVICE, "gid": GROUP}
    member = out["member"]
    assert member["rc"] == 0, member
    assert json.loads(member["out"])["mode"]  # a status object, found with no --socket
    stranger = out["stranger"]
    assert stranger["rc"] != 0 and "not open to this user" in stranger["err"], stranger
    assert "Traceback" not in stranger["err"]
    assert "result" in out["page_before"], out["page_before"]
    assert out["stop"]["rc"] == 0, out["stop"]
    assert "error" in out["page_down"]  # said, not hung, while no daemon runs
    assert "result" in out["page_after"], out["page_after"]  # the same page, the new daemon
    assert out["stop2"]["rc"] == 0 and out["daemon_rc"] == 0, out
    assert "Traceback" not in out["daemon_err"], out["daemon_err"]
