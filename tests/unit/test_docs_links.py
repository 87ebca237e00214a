"""The README and the manual hold together: every relative link points to a file that exists,
the README stays a ten-minute read (at most 200 lines), every page of docs/ is in the manual's
index (docs/manual.md), and every section of the benchmark tables (benchmarks/README.md) names
a script that exists. A table pasted as a script printed it (a code block) is checked against
the script: every word of its header line must be in the script's source, so a column that a
script renamed or dropped leaves a README that fails here, not one that is silently stale.

Links are Markdown's ``[text](target)`` and ``![alt](target)``, outside fenced code blocks and
inline code; ``http(s)://`` and ``mailto:`` targets and pure ``#anchors`` are not checked, and a
target's ``#anchor`` is dropped before the file is looked up.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README_MAX_LINES = 200
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
CODE_SPAN = re.compile(r"`+[^`]*`+")


def pages(root: Path = ROOT) -> list[Path]:
    """README.md, every docs/*.md and benchmarks/README.md under ``root``."""
    found = [root / "README.md", *sorted((root / "docs").glob("*.md")), root / "benchmarks" / "README.md"]
    return [p for p in found if p.is_file()]


def links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every Markdown link outside code."""
    out, fenced = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
            continue
        if fenced:
            continue
        out += [(number, m.group(1)) for m in LINK.finditer(CODE_SPAN.sub("", line))]
    return out


def broken_links(page: Path, root: Path = ROOT) -> list[str]:
    """One line per relative link of ``page`` whose file does not exist."""
    bad = []
    for number, target in links(page.read_text(encoding="utf-8")):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
            continue
        path = target.split("#", 1)[0]
        if not (page.parent / path).exists():
            bad.append(f"{page.relative_to(root)}:{number}: {target}")
    return bad


def test_every_relative_link_points_to_a_file():
    assert len(pages()) >= 3
    assert [line for page in pages() for line in broken_links(page)] == []


def test_the_readme_is_a_ten_minute_read():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines (at most {README_MAX_LINES})"


def test_the_quick_start_is_two_commands_and_the_second_is_what_ci_runs():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = quick.split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [line.split(" # ")[0].strip() for line in block.splitlines() if line.strip()]
    assert len(commands) == 2 and commands[0].endswith("&& cave run"), commands
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert commands[1] == ci[-1], "the README's test line and the last line of .ci/run differ"


def test_the_manual_lists_every_page():
    index = ROOT / "docs" / "manual.md"
    listed = {(index.parent / t.split("#")[0]).resolve() for _, t in links(index.read_text(encoding="utf-8"))}
    missing = [p.name for p in sorted((ROOT / "docs").glob("*.md")) if p != index and p.resolve() not in listed]
    assert missing == [], f"docs/manual.md does not link {missing}"
    assert (ROOT / "benchmarks" / "README.md").resolve() in listed
    assert "docs/manual.md" in {t for _, t in links((ROOT / "README.md").read_text(encoding="utf-8"))}


def test_every_benchmark_section_names_a_script_that_exists():
    text = (ROOT / "benchmarks" / "README.md").read_text(encoding="utf-8")
    heads = [h for h in text.splitlines() if h.startswith("## ")]
    named = [re.findall(r"benchmarks/(bench_\w+\.py)", h) for h in heads]
    assert [h for h, n in zip(heads, named) if not n] == [], "a section without the command that prints it"
    scripts = {p.name for p in (ROOT / "benchmarks").glob("bench_*.py")}
    assert {s for n in named for s in n} - scripts == set()
    assert scripts - {s for n in named for s in n} == set(), "a benchmark script with no section"


def stale_tables(text: str, folder: Path) -> list[str]:
    """Code blocks of a benchmark page whose header line has a word that is not in the source of
    the scripts its section names (``## Title (`python benchmarks/bench_x.py`)``)."""
    bad = []
    for section in re.split(r"^## ", text, flags=re.M)[1:]:
        head = section.splitlines()[0]
        names = re.findall(r"benchmarks/(bench_\w+\.py)", head)
        source = "".join((folder / n).read_text(encoding="utf-8") for n in names if (folder / n).is_file())
        for block in re.findall(r"^```[^\n]*\n(.*?)^```", section, flags=re.M | re.S):
            first = next((line for line in block.splitlines() if line.strip()), "")
            missing = sorted({w for w in re.findall(r"[A-Za-z][A-Za-z_]+", first) if w not in source})
            if missing:
                bad.append(f"{head.split(' (')[0]}: {first.strip()[:60]!r} has {missing}, not in {names}")
    return bad


def test_every_pasted_table_has_the_columns_its_script_prints():
    folder = ROOT / "benchmarks"
    text = (folder / "README.md").read_text(encoding="utf-8")
    assert text.count("\n```") >= 10  # the page has its tables
    assert stale_tables(text, folder) == []


def test_a_column_the_script_does_not_print_is_found(tmp_path):
    (tmp_path / "bench_x.py").write_text('print(f"{\'mesh\':<8} {\'faces\':>6}  ms/eye")\n')
    page = "## X (`python benchmarks/bench_x.py`)\n\n```\nmesh   faces  ms/eye\n```\n\n```\nmesh  faces  us/eye\n```\n"
    assert stale_tables(page, tmp_path) == ["X: 'mesh  faces  us/eye' has ['us'], not in ['bench_x.py']"]


def test_the_checker_finds_a_broken_link(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "there.md").write_text("# there\n")
    page = tmp_path / "README.md"
    page.write_text(
        "[ok](docs/there.md#a) [web](https://example.org/x) [top](#top) ![img](docs/gone.png)\n"
        "```\n[in code](nowhere.md)\n```\n`[inline](nowhere.md)` and [bad](docs/missing.md)\n"
    )
    assert broken_links(page, tmp_path) == ["README.md:1: docs/gone.png", "README.md:5: docs/missing.md"]
    assert pages(tmp_path) == [page, tmp_path / "docs" / "there.md"]
