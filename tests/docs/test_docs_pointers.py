"""Every pointer from the code to the documentation names something that exists: a page of docs/
(``docs/run-directory.md``), a section of controllers/README.md (``controllers/README.md §11``,
or ``README §11`` inside controllers/), and no pointer names a section of the top-level README,
which is a short front page now (its sections moved to the site)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: Where pointers are looked for: the code, the shipped study files, the tools and the tests.
SOURCES = [*ROOT.glob("quavmj/**/*.py"), *ROOT.glob("controllers/**/*.py"), *ROOT.glob("experiments/*"),
           *ROOT.glob("tools/**/*.py"), *ROOT.glob("tools/**/*.toml"), *ROOT.glob("tests/*.py"), ROOT / "pyproject.toml",
           ROOT / ".ci" / "run"]

DOC_PAGE = re.compile(r"docs/[\w./-]+?\.(?:md|png)")
SECTION = re.compile(r"(controllers/README\.md|README) §(\d+)")
#: How the top-level README's sections used to be named from the code.
README_SECTION = re.compile(r"""README(?:\.md)?,? (?:section )?["“]|README:? [A-Z][a-z]+ [a-z]|README ["“][A-Z]""")


def _texts():
    for path in SOURCES:
        if path.is_file() and path.suffix not in (".pyc",):
            yield path, path.read_text(encoding="utf-8", errors="replace")


def _sections() -> set[int]:
    text = (ROOT / "controllers" / "README.md").read_text(encoding="utf-8")
    return {int(m) for m in re.findall(r"^## (\d+)\.", text, flags=re.MULTILINE)}


def test_every_docs_page_named_in_the_code_exists():
    missing = sorted({f"{p.relative_to(ROOT)}: {m}" for p, text in _texts() for m in DOC_PAGE.findall(text)
                      if not (ROOT / m.rstrip(".")).exists()})
    assert not missing, missing


def test_every_controllers_readme_section_named_exists():
    sections = _sections()
    bad = []
    for p, text in _texts():
        rel = str(p.relative_to(ROOT))
        for where, n in SECTION.findall(text):
            if where == "README" and not rel.startswith("controllers/"):
                continue  # outside controllers/, a bare "README §" is caught by the next test
            if int(n) not in sections:
                bad.append(f"{rel}: {where} §{n}")
    assert not bad, f"no such section in controllers/README.md: {bad}"


def test_no_pointer_names_a_section_of_the_top_level_readme():
    bad = []
    for p, text in _texts():
        rel = str(p.relative_to(ROOT))
        if p == Path(__file__).resolve():
            continue  # this file quotes the old styles on purpose
        for i, line in enumerate(text.splitlines(), 1):
            line = line.replace("controllers/README.md", "")
            if README_SECTION.search(line) or (not rel.startswith("controllers/") and re.search(r"\bREADME §", line)):
                bad.append(f"{rel}:{i}: {line.strip()[:100]}")
    assert not bad, "point at a page of docs/ instead: " + "; ".join(bad)


def test_the_patterns_catch_what_they_are_for():
    """The old pointer styles are caught, the new ones pass."""
    for old in ['README "Environments"', '(README, section "Running")', '(README.md, section "Running",',
                "(README: Your own controller)"]:
        assert README_SECTION.search(old), old
    for fine in ["docs/environments.md", "controllers/README.md §3".replace("controllers/README.md", ""),
                 'readme = "README.md"', "the README's test command"]:
        assert not README_SECTION.search(fine), fine
    assert DOC_PAGE.findall("see docs/studies/robustness.md.") == ["docs/studies/robustness.md"]


def test_the_readme_links_exist():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#]+)\)", text)
    assert links and not [x for x in links if "://" not in x and not (ROOT / x).exists()]
