"""The operator page in a real headless browser (Debian's chromium, driven by selenium through
Debian's chromedriver; never a downloaded browser): load it, see the live plot move, set a
reference, and find the change in the daemon's MCAP log. And the page's gate, over plain HTTP:
the token, the Host and the Origin."""

import http.cookiejar
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.error
import urllib.request

import pytest

from rigd.logs.parts import read_log

from support.api_daemon import RIGD, ROOT, Daemon, at

CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")


@pytest.fixture
def browser():
    missing = [p for p in (CHROMIUM, DRIVER) if not os.path.exists(p)]
    if missing:
        if os.environ.get("RIGD_REQUIRE_BROWSER") == "1":
            pytest.fail(f"RIGD_REQUIRE_BROWSER=1 but {missing} missing (apt-get install "
                        f"chromium chromium-driver)")
        pytest.skip(f"no {missing} (apt-get install chromium chromium-driver)")
    os.environ.setdefault("SE_AVOID_STATS", "true")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="rigd-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for f in (*FLAGS, f"--user-data-dir={profile}", "--window-size=1400,900"):
        opts.add_argument(f)
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    drv.set_page_load_timeout(60)
    try:
        yield drv
    finally:
        drv.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _serve(d):
    p = subprocess.Popen([*RIGD, "ctl", "--socket", str(d.socket), "serve", "--port", "0"],
                         cwd=ROOT, env=d.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    line = p.stdout.readline()  # the URL, once it listens (bounded by the test's timeouts)
    assert "http://127.0.0.1:" in line, (line, p.poll())
    return p, line.rsplit(" at ", 1)[1].strip()


def test_set_a_reference_from_the_page_and_find_it_in_the_log(tmp_path, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import Select, WebDriverWait

    with Daemon(tmp_path, "loop.progress_s=0", "open_loop.until_s=0.0") as d:
        d.wait_ready()
        page, url = _serve(d)
        try:
            browser.get(url)
            wait = WebDriverWait(browser, 60)
            wait.until(ec.text_to_be_present_in_element((By.ID, "link"), "live"))
            wait.until(lambda b: b.find_element(By.ID, "t").text not in ("", "-"))
            t0 = float(browser.find_element(By.ID, "t").text)
            wait.until(lambda b: float(b.find_element(By.ID, "t").text) > t0)  # live samples
            assert browser.find_element(By.ID, "mode").text == "auto"
            assert "pi" in [o.text for o in Select(browser.find_element(
                By.ID, "switch-kind")).options]
            Select(browser.find_element(By.ID, "ref-tank")).select_by_visible_text("1")
            browser.find_element(By.ID, "ref-value").send_keys("13.5")
            browser.find_element(By.ID, "ref-set").click()
            wait.until(ec.text_to_be_present_in_element((By.ID, "msg"), "set_reference: ok"))
            browser.find_element(By.ID, "ref-value").clear()
            browser.find_element(By.ID, "ref-value").send_keys('{"kind":"sine"}')
            browser.find_element(By.ID, "ref-set").click()  # refused, the field named
            wait.until(ec.text_to_be_present_in_element((By.ID, "msg"), "signal.amplitude"))
            assert "err" in browser.find_element(By.ID, "msg").get_attribute("class")
            wait.until(lambda b: "cmd_set_reference" in b.find_element(By.ID, "events").text)
        finally:
            page.terminate()
            page.wait(timeout=30)
        assert d.ctl("stop").returncode == 0
        assert d.wait() == 0, d.err[-2000:]
    log = read_log(d.log)
    (ev,) = [e for e in log.events if e[2] == "cmd_set_reference"]
    assert "(operator page)" in ev[3] and '"value":13.5' in ev[3]
    i = at(log, ev[0])
    assert log.samples["yr1"][i] == 13.5 and log.samples["yr1"][i - 1] != 13.5


def test_the_daemons_own_page_keeps_its_gate(tmp_path):
    with Daemon(tmp_path, "loop.progress_s=0", "api.web_port=0") as d:
        d.wait_ready()
        with d.client() as c:
            url = c.call("status")["page"]
        base, token = url.split("/?token=")
        jar = http.cookiejar.CookieJar()
        web = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))

        def code(req) -> int:
            try:
                return web.open(req, timeout=30).status
            except urllib.error.HTTPError as exc:
                return exc.code

        assert code(base + "/") == 401  # no token, no page
        assert code(f"{base}/?token=wrong") == 403
        assert code(urllib.request.Request(url, headers={"Host": "evil.example"})) == 421
        assert code(url) == 200 and any(c.name == "rigd_token" for c in jar)  # now a cookie
        body = json.dumps({"method": "mark", "params": {"note": "from the page"}}).encode()
        cross = urllib.request.Request(base + "/rpc", body, {
            "Content-Type": "application/json", "Origin": "http://evil.example"})
        assert code(cross) == 403
        same = urllib.request.Request(base + "/rpc", body, {"Content-Type": "application/json"})
        reply = json.loads(web.open(same, timeout=30).read())
        assert reply["result"]["note"] == "from the page"
        assert d.stop() == 0, d.err[-6000:]
    marks = [e for e in read_log(d.log).events if e[2] == "cmd_mark"]
    assert len(marks) == 1 and "(operator page)" in marks[0][3]


def test_the_page_says_busy_when_the_daemon_is_full_not_that_none_runs(tmp_path):
    """Over api.max_clients the daemon answers the page's hello with busy and closes: the page
    hands that on (its script says "no daemon running" only for -32099, unreachable)."""
    import socket

    with Daemon(tmp_path, "loop.progress_s=0", "api.web_port=0", "api.max_clients=2") as d:
        d.wait_ready()
        with d.client() as c:
            url = c.call("status")["page"]
        base = url.split("/?token=")[0]
        web = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(
            http.cookiejar.CookieJar()))
        assert web.open(url, timeout=30).status == 200  # the token, now a cookie
        status = urllib.request.Request(base + "/rpc", json.dumps({"method": "status"}).encode(),
                                        {"Content-Type": "application/json"})
        held = []
        for _ in range(2):  # the owner's connections fill api.max_clients; the page is not one
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.settimeout(30.0)
            s.connect(str(d.socket))
            s.sendall(b'{"jsonrpc":"2.0","id":1,"method":"hello","params":{"client":"t"}}\n')
            assert b'"result"' in s.recv(65536)  # admitted: it holds a slot
            held.append(s)
        try:
            for _ in range(10):  # the busy line and the close race the page's hello: either way
                reply = json.loads(web.open(status, timeout=30).read())
                assert reply["error"]["code"] == -32001, reply
                assert "max_clients" in reply["error"]["message"], reply
        finally:
            for s in held:
                s.close()
        end = time.monotonic() + 30  # the daemon lets go of the slots as it finds them closed
        while "result" not in (reply := json.loads(web.open(status, timeout=30).read())):
            assert reply["error"]["code"] == -32001 and time.monotonic() < end, reply
            time.sleep(0.2)
        assert reply["result"]["loop"]["ticks"] > 0
        assert d.stop() == 0, d.err[-6000:]


def test_the_page_shows_history_the_phase_the_law_and_when_no_daemon_runs(tmp_path, browser):
    """Loaded a few seconds into a run: the plots start from the daemon's recent samples and the
    legends show the newest values; the header names the open-loop phase, then the closed loop
    and, after a switch from the page, PI with PI's gains; every control is labelled; when the
    daemon stops, the page says no daemon runs."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select, WebDriverWait

    with Daemon(tmp_path, "loop.progress_s=0", "open_loop.until_s=600",
                duration=900.0) as d:
        d.wait_ready()
        page, url = _serve(d)
        try:
            with d.client() as c:
                while (t_load := c.call("status")["t"]) < 3.0:
                    time.sleep(0.2)
            browser.get(url)
            wait = WebDriverWait(browser, 60)
            text = lambda i: browser.find_element(By.ID, i).text
            wait.until(lambda b: text("link") == "live")
            first = browser.execute_script("return data.t[0]")
            assert first is not None and first < t_load - 2.0, (first, t_load)  # history
            wait.until(lambda b: text("phase") == "open loop until 600 s, then ablsmc")
            assert text("kind") == "ablsmc (not acting)"
            values = lambda: browser.execute_script(
                "return [...document.querySelectorAll('#levels .u-value, #pumps .u-value')]"
                ".map(e => e.textContent)")
            wait.until(lambda b: len(values()) == 8 and "--" not in values())
            unlabelled = browser.execute_script(
                "return [...document.querySelectorAll('#controls input, #controls select')]"
                ".filter(e => !e.closest('label')).map(e => e.id)")
            assert unlabelled == []
            assert browser.execute_script(
                "const l = document.getElementById('events');"
                "return document.getElementById(l.getAttribute('aria-labelledby')).textContent"
            ) == "Events, newest first"
            assert d.ctl("manual", "1", "1").returncode == 0
            assert d.ctl("auto").returncode == 0  # closes the loop before 600 s
            wait.until(lambda b: text("phase") == "closed loop, ablsmc")
            Select(browser.find_element(By.ID, "switch-kind")).select_by_visible_text("pi")
            browser.find_element(By.ID, "switch").click()
            wait.until(lambda b: text("phase") == "closed loop, pi")
            wait.until(lambda b: text("kind").startswith("pi") and text("gains-law") == "pi")
            assert "tau_c_s=" in text("gains-now") and "C=" not in text("gains-now")
            placeholder = browser.find_element(By.ID, "gains").get_attribute("placeholder")
            assert placeholder.startswith("tau_c_s="), placeholder
            assert d.ctl("stop").returncode == 0
            assert d.wait() == 0, d.err[-2000:]
            wait.until(lambda b: text("link").startswith("no daemon running"))
        finally:
            page.terminate()
            page.wait(timeout=30)


def test_the_page_shows_the_runs_metadata_as_text(tmp_path, browser):
    """[run] in the header, as text: HTML in a note is shown, never parsed or run."""
    from selenium.webdriver.support.ui import WebDriverWait

    cfg = tmp_path / "meta.toml"
    cfg.write_text('[run]\noperator = "Ana"\ntags = ["step", "<b>x</b>"]\n'
                   'note = "<img src=x onerror=\\"document.title=\'pwned\'\\">"\n')
    with Daemon(tmp_path, "loop.progress_s=0", "loop.speed=1", clock="virtual",
                duration=600.0, config=str(cfg)) as d:
        d.wait_ready()
        page, url = _serve(d)
        try:
            browser.get(url)
            want = ("run: operator Ana, tags step,<b>x</b>; note <img src=x "
                    "onerror=\"document.title='pwned'\">")
            run = lambda: browser.execute_script("return document.getElementById('run')"
                                                 ".textContent")
            WebDriverWait(browser, 60).until(lambda b: run() == want)
            assert browser.execute_script(
                "return document.querySelectorAll('#run *, img').length") == 0
            assert browser.title == "rigd operator"
        finally:
            page.terminate()
            page.wait(timeout=30)
