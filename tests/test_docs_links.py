"""The documentation holds together: links resolve, the README stays a front page.

* Every relative link and image of ``README.md``, ``CHANGELOG.md`` and ``docs/*.md``
  names a file or folder of the repository, and a ``#anchor`` into a Markdown file names
  one of its headings, by GitHub's slug rules (lower case, punctuation dropped, spaces to
  hyphens, ``-1``, ``-2`` for repeated headings). Links in code blocks and code spans are
  not links and are skipped, as are external ones (``https:``, ``mailto:``).
* The README is at most 250 lines, its test command is the one ``.ci/run`` runs, and the
  venv is activated before the first bare ``l1wbc`` command.
* No file cites the design document that was never in the repository.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
MAX_README_LINES = 250

_FENCE = re.compile(r"^\s*(```|~~~)")
_CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1")
_INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
_REFERENCE = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$")
_HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
_EXTERNAL = re.compile(r"^(?:[a-zA-Z][a-zA-Z0-9+.-]*:|//)")


def _prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) of every line outside fenced code blocks."""
    lines, fenced = [], False
    for number, line in enumerate(text.splitlines(), start=1):
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            lines.append((number, line))
    return lines


def _code_lines(text: str) -> list[str]:
    """Every line inside fenced code blocks."""
    lines, fenced = [], False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
        elif fenced:
            lines.append(line)
    return lines


def links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every inline link, image and reference definition outside
    code blocks and code spans."""
    found = []
    for number, line in _prose_lines(text):
        prose = _CODE_SPAN.sub("", line)
        found += [(number, m.group(1)) for m in _INLINE.finditer(prose)]
        reference = _REFERENCE.match(prose)
        if reference:
            found.append((number, reference.group(1)))
    return found


def slug(heading: str) -> str:
    """GitHub's anchor of a heading's text (before the duplicate suffix)."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link reads as its text
    text = text.replace("`", "").replace("*", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """The anchors GitHub gives the headings of the Markdown file ``path``."""
    seen: dict[str, int] = {}
    result = set()
    for _, line in _prose_lines(path.read_text(encoding="utf-8")):
        match = _HEADING.match(line)
        if not match:
            continue
        base = slug(match.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        result.add(base if count == 0 else f"{base}-{count}")
    return result


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    """One line per link of ``path`` that does not resolve inside ``root``."""
    problems = []
    for number, target in links(path.read_text(encoding="utf-8")):
        where = f"{path.relative_to(root)}:{number}: {target!r}"
        if not target:
            problems.append(f"{where} is empty")
            continue
        if _EXTERNAL.match(target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.is_relative_to(root):
            problems.append(f"{where} points outside the repository")
        elif not dest.exists():
            problems.append(f"{where}: no such file or folder")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            problems.append(f"{where}: {dest.name} has no heading with anchor #{anchor}")
    return problems


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path: Path) -> None:
    assert links(path.read_text(encoding="utf-8")), \
        f"{path.name} has no links at all: is the link pattern still right?"
    assert broken_links(path) == []


def test_github_slugs() -> None:
    assert slug("How the L1 command enters the whole-body QP (`qp_wbc`)") == \
        "how-the-l1-command-enters-the-whole-body-qp-qp_wbc"
    assert slug("The known weakness of D(s) = 1/s") == "the-known-weakness-of-ds--1s"
    assert slug("Overriding keys: `--set key=value`") == "overriding-keys---set-keyvalue"
    assert slug("The paper's robot") == "the-papers-robot"


def test_the_checker_finds_broken_files_and_anchors_and_skips_code(tmp_path: Path) -> None:
    root = tmp_path.resolve()
    (root / "docs").mkdir()
    (root / "docs" / "other.md").write_text("# Other\n\n## A part\n\n## A part\n")
    page = root / "docs" / "page.md"
    page.write_text(
        "# Page\n\n[ok](other.md#a-part) [ok, the second](other.md#a-part-1) [ok](#page)\n"
        "[no file](nowhere.md) [no anchor](other.md#no-such-part) [up](../../x.md)\n"
        "![no image](img/none.png) `[in a code span](missing.md)` [web](https://x.org/a.md)\n"
        "```\n[in a code block](missing-too.md)\n```\n")
    problems = broken_links(page, root)
    assert len(problems) == 4, problems
    assert [p.split(": ")[1] for p in problems] == [
        "'nowhere.md'", "'other.md#no-such-part'", "'../../x.md' points outside the repository",
        "'img/none.png'"]


def test_the_readme_is_a_front_page() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines"


def _ci_test_command() -> str:
    commands = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
                if "pytest" in line and not line.lstrip().startswith("#")]
    assert len(commands) == 1, commands
    return commands[0]


def test_the_readme_test_command_is_the_one_ci_runs() -> None:
    readme = [line.strip() for line in _code_lines(README.read_text(encoding="utf-8"))
              if "pytest" in line]
    assert readme == [_ci_test_command()]


def test_the_venv_is_activated_before_the_first_bare_l1wbc_command() -> None:
    code = [line.strip() for line in _code_lines(README.read_text(encoding="utf-8"))]
    activate = code.index("source .venv/bin/activate")
    bare = [i for i, line in enumerate(code) if re.match(r"l1wbc\b", line)]
    assert bare and activate < bare[0]


def test_no_citation_of_the_missing_design_document() -> None:
    missing = "design" + ".md"
    cited = []
    for folder in ("robots", "l1", "wbc", "scenarios", "tests", "benchmarks", "examples",
                   "docs"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".md", ".toml") and path.is_file():
                if missing in path.read_text(encoding="utf-8", errors="replace"):
                    cited.append(str(path.relative_to(ROOT)))
    cited += [p.name for p in DOCS[:2] if missing in p.read_text(encoding="utf-8")]
    assert cited == []
