"""The docs site builds in strict mode: a broken link or anchor, a page outside the nav, or a
docstring the API reference cannot render fails it; the reference shows the log API."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_docs_build_strict(tmp_path):
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                        "--site-dir", str(tmp_path / "site")], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    ref = (tmp_path / "site" / "reference" / "logs" / "index.html").read_text()
    for name in ("load_all", "to_pandas", "time_of", "summary", "Command"):
        assert name in ref, name
    assert (tmp_path / "site" / "logging" / "index.html").exists()


def test_every_docs_page_is_in_the_nav():
    """mkdocs warns (strict: fails) on a page outside the nav; this names it plainly."""
    nav = (ROOT / "mkdocs.yml").read_text()
    pages = [p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")]
    assert [p for p in pages if f" {p}\n" not in nav] == []
