"""`rigd replay` of corrupt, truncated and foreign MCAP files: a clear error (exit 2) or a
recovery (exit 0 with what was lost on stderr), never a traceback."""

import json
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer

from rigd import cli


@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    """A real log of 300 s on the virtual clock: several chunks, so cuts leave some whole."""
    p = tmp_path_factory.mktemp("replay") / "good.mcap"
    assert cli.main(["run", "--duration", "300", "--log", str(p), "--json"]) == 0
    with open(p, "rb") as f:
        summary = make_reader(f).get_summary()
    n = sum(summary.statistics.channel_message_counts.values())
    assert n > 30000
    return p


def replay(path, capsys):
    code = cli.main(["replay", str(path), "--json"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code in (0, 2), (code, err)
    if code == 2:
        assert str(path) in err  # the error names the file
        return code, None, err
    return code, json.loads(out), err


SLOW = settings(max_examples=25, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@SLOW
@given(frac=st.floats(0.0, 1.0))
def test_truncated_log_replays_what_is_whole_or_says_why(frac, good_log, tmp_path, capsys):
    data = good_log.read_bytes()
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:int(len(data) * frac)])
    code, summary, err = replay(p, capsys)
    if code == 0:
        assert 0 <= summary["ticks"] <= 30001
        if frac < 0.999:
            assert err.strip(), "a cut log must report what was lost"


@SLOW
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 64))
def test_corrupted_bytes_never_traceback(seed, n, good_log, tmp_path, capsys):
    rng = random.Random(seed)
    b = bytearray(good_log.read_bytes())
    for _ in range(n):
        b[rng.randrange(len(b))] = rng.randrange(256)
    p = tmp_path / "corrupt.mcap"
    p.write_bytes(bytes(b))
    replay(p, capsys)


@pytest.mark.parametrize("content, why", [
    (b"", "not a rigd log"), (b"\x89PNG\r\n\x1a\n" + bytes(100), "not an MCAP file"),
    (b"hello\n" * 50, "not an MCAP file"), (b"\x89MCAP0\r\n", "not a rigd log"),
])
def test_not_mcap_is_a_clear_error(content, why, tmp_path, capsys):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    code, _, err = replay(p, capsys)
    assert code == 2 and why in err


def test_foreign_mcap_is_a_clear_error(tmp_path, capsys):
    """A valid MCAP from some other program (a JSON /imu topic): not a rigd log."""
    p = tmp_path / "foreign.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("Imu", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/imu", "json", sid)
        for i in range(100):
            w.add_message(cid, i * 1000, json.dumps({"ax": i}).encode(), i * 1000)
        w.finish()
    code, _, err = replay(p, capsys)
    assert code == 2 and "not a rigd log" in err


def test_a_directory_and_a_missing_file_are_clear_errors(tmp_path, capsys):
    for p in (tmp_path, tmp_path / "missing.mcap"):
        code, _, err = replay(p, capsys)
        assert code == 2
