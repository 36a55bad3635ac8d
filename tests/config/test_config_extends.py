"""Config composition (`extends`): a file over the one it extends, tables merged key by key,
arrays and values replaced; every problem with the chain a config error naming the file that
says `extends` (exit 2, no traceback, no hang); an error in a key naming the file it came from;
the shipped lab templates as the README's commands had them."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rigd.config import ConfigError, dump, load, loads
from rigd.config.loader import flatten

ROOT = Path(__file__).resolve().parents[2]
HOST = ["driver.host=10.0.0.9"]


def write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def err(path: Path, sets=None) -> str:
    with pytest.raises(ConfigError) as ei:
        load(path, sets)
    return str(ei.value)


def test_tables_merge_key_by_key_and_arrays_replace(tmp_path):
    write(tmp_path, "base/base.toml", '[loop]\nrate_hz = 50.0\nprogress_s = 0.0\n'
          '[open_loop]\nuntil_s = 7.0\nu = [1.0, 1.0]\n[driver]\nkind = "sim"\nseed = 3\n'
          '[[driver.tanks]]\nh0 = 1.0\n[[driver.tanks]]\nh0 = 2.0\n')
    write(tmp_path, "base/mid.toml", 'extends = "base.toml"\n[loop]\nrate_hz = 20.0\n')
    top = write(tmp_path, "top.toml", 'extends = "base/mid.toml"\n[open_loop]\nu = [2.0, 3.0]\n'
                '[driver]\n[[driver.tanks]]\nh0 = 4.0\n[[driver.tanks]]\nh0 = 5.0\n')
    cfg = load(top)
    assert cfg.loop.rate_hz == 20.0 and cfg.loop.progress_s == 0.0  # mid over base, merged
    assert cfg.open_loop.until_s == 7.0 and cfg.open_loop.u == [2.0, 3.0]  # the array replaced
    assert cfg.driver.seed == 3 and [t.h0 for t in cfg.driver.tanks] == [4.0, 5.0]
    assert dump(cfg) == dump(loads(flatten(top)))  # a study's base, composed, is the same
    assert "extends" not in dump(cfg)


def test_set_goes_over_the_composed_config_and_names_itself(tmp_path):
    write(tmp_path, "base.toml", "[loop]\nrate_hz = 50.0\n")
    top = write(tmp_path, "top.toml", 'extends = "base.toml"\n')
    assert load(top, ["loop.rate_hz=25"]).loop.rate_hz == 25.0
    assert err(top, ["loop.rate_hz=-1"]).startswith("--set loop.rate_hz=-1: loop.rate_hz:")


def test_an_error_in_a_key_names_the_file_it_came_from(tmp_path):
    write(tmp_path, "base.toml", '[rig]\ntanks = "two"\n[loop]\nrate_hz = inf\n')
    top = write(tmp_path, "top.toml", 'extends = "base.toml"\n[pumps]\nu_max = "high"\n')
    lines = err(top).splitlines()
    assert any(ln.startswith(f"{tmp_path / 'base.toml'}: rig.tanks:") for ln in lines), lines
    assert any(ln.startswith(f"{top}: pumps.u_max:") for ln in lines), lines
    write(tmp_path, "base.toml", "[loop]\nrate_hz = inf\n")
    msg = err(top, ["pumps.u_max=5"])  # no --set caused it: the file, and the sets with it
    assert msg.startswith(f"{tmp_path / 'base.toml'} (with --set pumps.u_max=5): loop.rate_hz:"
                          ) and "finite number" in msg, msg


def test_a_missing_key_names_the_last_file_that_gives_its_table():
    msg = err(ROOT / "config" / "lab-step.toml")
    assert msg.startswith(f"{ROOT / 'config' / 'lab.toml'}: driver.host: required"), msg


@pytest.mark.parametrize("value, said", [
    ("3", "must be the path of the config file this one extends, as a string (got 3)"),
    ('""', "as a string (got '')"),
    ("[\"a.toml\"]", "(got ['a.toml'])"),
    ("{ path = \"a.toml\" }", "(got {'path': 'a.toml'})"),
    ('"nope.toml"', "nope.toml: no such file"),
    ('"."', "is a directory, not a config file"),
    ('"fifo"', "is a FIFO, not a config file"),
    ('"/dev/zero"', "is a character device, not a config file"),
    ('"huge.toml"', "larger than 1048576: not a config file"),
    ('"bad.toml"', "bad.toml: not valid TOML"),
    ('"dangling.toml"', "no such file (a dangling symlink)"),
    ('"a\\u0000b"', "holds a NUL"),
    ('"\\u001b[31mred"', "\\x1b[31mred: no such file"),
])
def test_a_bad_extends_names_the_file_and_the_key(tmp_path, value, said):
    os.mkfifo(tmp_path / "fifo")
    write(tmp_path, "huge.toml", "# x\n" * 300_000)
    write(tmp_path, "bad.toml", "[loop\n")
    (tmp_path / "dangling.toml").symlink_to(tmp_path / "gone.toml")
    top = write(tmp_path, "top.toml", f"extends = {value}\n")
    msg = err(top)
    assert said in msg and "\n" not in msg and "\x1b" not in msg, msg
    if "not valid TOML" not in said:
        assert msg.startswith(f"{top}: extends: "), msg


def test_a_cycle_and_an_endless_chain_are_refused(tmp_path):
    write(tmp_path, "a.toml", 'extends = "sub/b.toml"\n')
    write(tmp_path, "sub/b.toml", 'extends = "../a.toml"\n')
    msg = err(tmp_path / "a.toml")
    assert "sub/b.toml: extends: ../a.toml makes a cycle: " in msg and msg.endswith(
        "a.toml -> " + str(tmp_path / "sub" / "b.toml") + " -> " + str(
            tmp_path / "sub" / "../a.toml")), msg
    write(tmp_path, "self.toml", 'extends = "self.toml"\n')
    assert "extends: self.toml makes a cycle" in err(tmp_path / "self.toml")
    for i in range(40):
        write(tmp_path, f"c{i}.toml", f'extends = "c{i + 1}.toml"\n')
    assert "a chain of more than 16 files" in err(tmp_path / "c0.toml")


def test_the_cli_says_it_in_one_line_exit_2(tmp_path):
    write(tmp_path, "a.toml", 'extends = "b.toml"\n')
    write(tmp_path, "b.toml", 'extends = "a.toml"\n')
    r = subprocess.run([sys.executable, "-m", "rigd", "check", "--config", "a.toml"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.splitlines()[1] == "b.toml: extends: a.toml makes a cycle: a.toml -> " \
        "b.toml -> a.toml", r.stderr


def test_the_lab_templates_are_the_readmes_former_commands():
    """lab-step.toml and lab-identify.toml are lab.toml with what the README once put on the
    command line (the same resolved config, but the log path they now hold)."""
    lab = ROOT / "config" / "lab.toml"
    law = ["controller.kind=open_loop", "open_loop.until_s=0"]
    step = ['controller.open_loop.u=[{kind="step",before=0,after=3,at_s=5},'
            '{kind="step",before=0,after=3,at_s=5}]', "rig.duration_s=300",
            'log.path="runs/step.mcap"']
    ident = ['controller.open_loop.u=[{kind="prbs",low=1,high=4,bit_s=5,order=10,seed=1},'
             '{kind="prbs",low=1,high=4,bit_s=5,order=10,seed=2}]', "rig.duration_s=600",
             'log.path="runs/id.mcap"']
    for name, sets in (("lab-step.toml", step), ("lab-identify.toml", ident)):
        assert dump(load(ROOT / "config" / name, HOST)) == dump(load(lab, HOST + law + sets))
    sim = load(ROOT / "config" / "sim-identify.toml").controller.open_loop.u
    assert load(ROOT / "config" / "lab-identify.toml", HOST).controller.open_loop.u == sim


def test_a_file_read_again_is_its_text_now_and_no_load_reaches_the_next(tmp_path):
    """A file's parse is kept by its text (rigd.config.compose): a load that overrides an
    array's element leaves the next load of the same file as the file says; a
    file edited since (SIGHUP's reload) is read as it is now, its error named as before."""
    base = write(tmp_path, "base.toml", "[metrics]\nwindow_s = [40.0, 60.0]\n")
    top = write(tmp_path, "top.toml", 'extends = "base.toml"\n[loop]\nrate_hz = 50.0\n')
    assert tuple(load(top, ["metrics.window_s[0]=10.0"]).metrics.window_s) == (10.0, 60.0)
    again = load(top)  # the override went into the first load's copy of the array
    assert tuple(again.metrics.window_s) == (40.0, 60.0) and again.loop.rate_hz == 50.0
    write(tmp_path, "top.toml", 'extends = "base.toml"\n[loop]\nrate_hz = 20.0\n')
    assert load(top).loop.rate_hz == 20.0
    write(tmp_path, "base.toml", "[metrics\n")
    for _ in range(2):  # a refused text, read again: the same error
        assert err(top).startswith(f"{base}: not valid TOML")
