"""The README and docs/ point at things that exist: every link and image path is a file or
folder of the repository, every repository path named in backticks exists, every `make X` names
a Makefile target, and the README's commands table lists every target once.

Plain Python (no jax, no project import), so it runs in a second: `make docs-check` runs this
file as a script, and `make test` collects it with the rest of the suite.
"""
from __future__ import annotations

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAKEFILE = ROOT / "Makefile"
README_MAX_LINES = 130

# [text](target) and ![alt](target), with an optional "title"; <img src="target">
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_IMG = re.compile(r"<img\b[^>]*\bsrc=[\"']([^\"']+)[\"']", re.IGNORECASE)
# `path` in backticks: one token under a top-level folder, a file with an extension or a folder
_TOP = ("docs", "scripts", "experiments", "models", "tests", "morpholander_jax", "examples")
_PATH = re.compile(r"`((?:%s)/[^`\s]*)`" % "|".join(_TOP))
_EXT = re.compile(r"\.(py|md|json|jsonl|png|gif|sh|xml|toml|txt|csv)$")
_MAKE = re.compile(r"`make ([A-Za-z0-9_.-]+)")
_RULE = re.compile(r"^([A-Za-z0-9_][A-Za-z0-9_.-]*)\s*:(?!=)", re.MULTILINE)


def _docs() -> list[pathlib.Path]:
    return [README, *sorted((ROOT / "docs").glob("*.md"))]


def _strip_code_blocks(text: str) -> str:
    """The text outside ``` fences (a fenced shell example is not a link)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.MULTILINE | re.DOTALL)


def _link_targets(text: str) -> list[str]:
    text = _strip_code_blocks(text)
    return _LINK.findall(text) + _IMG.findall(text)


def make_targets() -> set[str]:
    return set(_RULE.findall(MAKEFILE.read_text())) - {"PHONY"}


def phony_targets() -> list[str]:
    match = re.search(r"^\.PHONY\s*:(.*)$", MAKEFILE.read_text(), re.MULTILINE)
    return match.group(1).split() if match else []


def commands_table(text: str) -> list[str]:
    """The make targets of the README's commands table, one per row, in order."""
    section = re.search(r"^##+ [^\n]*[Cc]ommands[^\n]*\n(.*?)(?=^##+ |\Z)", text, re.MULTILINE | re.DOTALL)
    assert section, "README.md has no '## ... Commands' section"
    rows = [line for line in section.group(1).splitlines() if line.startswith("|")]
    return [m.group(1) for line in rows if (m := re.match(r"\|\s*`make ([A-Za-z0-9_.-]+)", line))]


def anchors(markdown: str) -> set[str]:
    """GitHub's ids of a page's headings: lower case, punctuation dropped, spaces as hyphens."""
    headings = re.findall(r"^#+\s+(.*?)\s*$", _strip_code_blocks(markdown), re.MULTILINE)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}


def test_links_and_images_point_at_files():
    missing = []
    for doc in _docs():
        for target in _link_targets(doc.read_text()):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target):
                continue  # a URL
            path, _, anchor = target.partition("#")
            file = doc.parent / path if path else doc
            if not file.exists():
                missing.append(f"{doc.relative_to(ROOT)}: ({target})")
            elif anchor and file.suffix == ".md" and anchor not in anchors(file.read_text()):
                missing.append(f"{doc.relative_to(ROOT)}: ({target}): no such heading")
    assert not missing, "links to missing files or headings:\n" + "\n".join(missing)


def test_paths_in_backticks_exist():
    missing = []
    for doc in _docs():
        for token in _PATH.findall(_strip_code_blocks(doc.read_text())):
            token = token.rstrip(".,;:")
            if re.search(r"[<>*{}\[\]|$]", token) or not (token.endswith("/") or _EXT.search(token)):
                continue  # a pattern or placeholder, or a dotted name rather than a file
            if not (ROOT / token).exists():
                missing.append(f"{doc.relative_to(ROOT)}: `{token}`")
    assert not missing, "paths that do not exist:\n" + "\n".join(missing)


def test_make_commands_name_existing_targets():
    targets = make_targets()
    unknown = [f"{doc.relative_to(ROOT)}: make {name}" for doc in _docs()
               for name in _MAKE.findall(doc.read_text()) if name not in targets]
    assert not unknown, f"make targets that the Makefile lacks (it has {sorted(targets)}):\n" + "\n".join(unknown)


def test_commands_table_lists_every_target_once():
    listed = commands_table(README.read_text())
    targets = make_targets()
    assert listed, "README.md's commands table lists no `make` target"
    assert not [t for t in listed if t not in targets], f"not in the Makefile: {[t for t in listed if t not in targets]}"
    assert len(listed) == len(set(listed)), f"listed twice: {sorted({t for t in listed if listed.count(t) > 1})}"
    absent = [t for t in phony_targets() if t not in listed]
    assert not absent, f"Makefile targets missing from README.md's commands table: {absent}"


def test_readme_stays_short():
    lines = len(README.read_text().splitlines())
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines; details belong in docs/"


def _self_test():
    """The checks catch what they are for, on made-up text."""
    assert _link_targets("![a](docs/x.png) [b](docs/y.md#top) <img src='z.gif'>") == ["docs/x.png", "docs/y.md#top", "z.gif"]
    assert _link_targets("```\n[a](nowhere.md)\n```\n") == []
    assert anchors("# T\n### On a GPU\n## `make train` on a CPU (`experiments/cpu.py`)\n") == {
        "t", "on-a-gpu", "make-train-on-a-cpu-experimentscpupy"}
    assert _PATH.findall("`docs/bench/` and `tests/policy_fixtures.linear_policy` and `runs/x`") == [
        "docs/bench/", "tests/policy_fixtures.linear_policy"]
    assert commands_table("# t\n## Commands\n| command | what |\n|---|---|\n| `make a X=1` | . |\n"
                          "| `make b` | . |\n## Layout\n| `make c` | . |\n") == ["a", "b"]


def test_checks_parse_what_they_check():
    _self_test()


if __name__ == "__main__":
    failed = 0
    for name, fn in sorted(globals().items()):
        if name.startswith("test_") and callable(fn):
            try:
                fn()
            except AssertionError as exc:
                failed += 1
                print(f"FAIL {name}: {exc}")
    print(f"docs-check: {'ok' if not failed else f'{failed} failed'}")
    sys.exit(1 if failed else 0)
