"""The docs a new maintainer starts from hold together: the README is a landing page under
10 KB whose table of contents reaches every docs/ page, every relative link in the README and
docs/ names a file (and a heading) that exists, and nothing cites a file the repository does not
have (the paper's account is docs/paper.md).

Which pages the README must link: every page directly in docs/. A page in a subfolder of docs/
(a generated report beside its figures, such as docs/reproduction/REPORT.md) may instead be
linked from a docs/ page, its subject's page, so long as some page links it: none is an orphan."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_BYTES = 10_000
MISSING = "equations" + ".md"  # spelt in two, so that this file does not cite it itself

LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.M)
FENCE = re.compile(r"^(```|~~~)")


def pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


def prose(text: str) -> str:
    """The text outside fenced code blocks and inline code: links there are not links."""
    out, fence = [], False
    for line in text.splitlines():
        if FENCE.match(line.lstrip()):
            fence = not fence
            continue
        if not fence:
            out.append(re.sub(r"`[^`]*`", "", line))
    return "\n".join(out)


def links(page: Path) -> list[str]:
    text = prose(page.read_text())
    return LINK.findall(text) + REF_DEF.findall(text)


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: the rendered text lowercased, punctuation other than
    '-' and '_' dropped, each space a '-'."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link renders as its text
    text = text.replace("`", "").replace("*", "").strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    fence = False
    for line in page.read_text().splitlines():
        if FENCE.match(line.lstrip()):
            fence = not fence
        m = None if fence else re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            base = slug(m.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f"{base}-{n}")
    return out


def targets(page: Path) -> list[tuple[str, Path, str]]:
    """(link as written, the file it names, its #anchor or '') for each relative link."""
    out = []
    for link in links(page):
        if re.match(r"[a-z][a-z0-9+.-]*:", link, re.I) or link.startswith("//"):
            continue  # an absolute URL (https:, mailto:): not a file of the repository
        path, _, anchor = link.partition("#")
        file = (page.parent / unquote(path)).resolve() if path else page
        out.append((link, file, unquote(anchor)))
    return out


def repo_files() -> list[Path]:
    """The repository's files: what git tracks or would track (not .venv, build products or
    logs, which .gitignore leaves out)."""
    try:
        names = subprocess.run(["git", "ls-files", "-z", "--cached", "--others",
                                "--exclude-standard"], cwd=ROOT, capture_output=True,
                               check=True).stdout.decode().split("\0")
        return [ROOT / n for n in names if n and (ROOT / n).is_file()]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: walk the tree
        skip = {".git", ".venv", "build", "runs", "__pycache__", ".pytest_cache", ".hypothesis"}
        return [p for p in ROOT.rglob("*") if p.is_file() and p.suffix != ".so"
                and not skip & set(p.relative_to(ROOT).parts)
                and not any(part.endswith(".egg-info") for part in p.parts)]


def test_the_readme_is_a_landing_page_under_10_kb():
    size = len(README.read_bytes())
    assert size < MAX_README_BYTES, f"README.md is {size} bytes: move detail into docs/"


def test_every_docs_page_is_linked():
    from_readme = {f for _, f, _ in targets(README)}
    from_docs = {f for p in pages() for _, f, _ in targets(p) if f != p}
    top = [p for p in pages() if p.parent == DOCS]
    unlinked = [str(p.relative_to(ROOT)) for p in top if p not in from_readme]
    assert unlinked == [], f"docs pages the README's table of contents does not link: {unlinked}"
    nested = [p for p in pages() if p.parent != DOCS]
    orphans = [str(p.relative_to(ROOT)) for p in nested
               if p not in from_readme and p not in from_docs]
    assert orphans == [], f"docs pages no page links: {orphans}"


DIARY = re.compile(r"\bissues? ?#?\d+|\b(first|second|third|fourth|fifth) round\b|\bthe review\b"
                   r"|\bsession \d+|\b(went|came down|dropped) from\b", re.IGNORECASE)


def test_the_user_docs_say_what_rigd_does_not_how_it_got_there():
    """Development history (issue numbers, rounds, reviews, "went from") belongs in git."""
    found = [f"{p.relative_to(ROOT)}:{i}: {m.group(0)}" for p in [README, *pages()]
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             for m in [DIARY.search(line)] if m]
    assert found == [], found


def test_every_relative_link_names_a_file_and_heading_that_exist():
    broken = []
    for page in [README, *pages()]:
        for link, file, anchor in targets(page):
            where = f"{page.relative_to(ROOT)}: ({link})"
            if not file.exists():
                broken.append(f"{where}: no file {file.relative_to(ROOT) if file.is_relative_to(ROOT) else file}")
            elif anchor and file.suffix == ".md" and anchor not in anchors(file):
                broken.append(f"{where}: no heading #{anchor} in {file.relative_to(ROOT)}")
    assert broken == [], "\n".join(broken)


def test_nothing_cites_a_missing_paper_reading():
    """The paper's account is docs/paper.md; the reading it was written from is not part of the
    repository, so no file may send a reader there."""
    citing = []
    for f in repo_files():
        try:
            if MISSING.encode() in f.read_bytes():
                citing.append(str(f.relative_to(ROOT)))
        except OSError:
            continue
    assert citing == [], f"files citing {MISSING}, which the repository lacks: {citing}"


def test_the_slug_rule_matches_githubs():
    """A few headings of these docs with GitHub's anchors for them, so the anchor check above
    tests against the rule GitHub applies rather than against itself."""
    assert slug("Serial DAQ (`kind = \"serial\"`)") == "serial-daq-kind--serial"
    assert slug("The plant (1)-(2), (64)-(77)") == "the-plant-1-2-64-77"
    assert slug("The parameter estimator (Section 6.1, (68)-(70))") == \
        "the-parameter-estimator-section-61-68-70"
    assert slug("`rigd ctl`") == "rigd-ctl"
    assert slug("replay, recover, identify") == "replay-recover-identify"
