"""The docs keep to the command line as it is: every `wastesort …` line they show names a command
that exists (its `--help` exits 0) and only options that command accepts, and README's links into
BENCHMARKS land on a heading. A renamed command or option fails here."""

import re
from functools import cache
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from wastesort.cli import app

REPO = Path(__file__).resolve().parents[1]
DOCS = [
    REPO / "README.md",
    REPO / "docs" / "BENCHMARKS.md",
    REPO / "docs" / "RELIABILITY.md",
    REPO / "docs" / "images" / "README.md",
    REPO / "models" / "MODEL_CARD.md",
    REPO / "models" / "README.md",
    *sorted((REPO / "docs" / "design").glob("*.md")),
]
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def _code_lines(text: str) -> list[str]:
    """The command lines of fenced blocks (a line indented under a `wastesort` line continues
    it) and of inline code spans."""
    lines, fenced = [], False
    for raw in text.splitlines():
        if raw.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if fenced:
            body = raw.split(" # ")[0].rstrip()
            if body.startswith("wastesort "):
                lines.append(body)
            elif lines and body[:1].isspace() and body.strip().startswith(("[", "--")):
                lines[-1] += " " + body.strip()
            elif "wastesort " in body and not body.startswith(" "):
                lines.append(body[body.index("wastesort ") :])
        else:
            lines += [m.split(" # ")[0] for m in re.findall(r"`(wastesort [^`]+)`", raw)]
    return lines


def _shown_commands() -> list[tuple[str, str]]:
    return [
        (doc.relative_to(REPO).as_posix(), line)
        for doc in DOCS
        for line in _code_lines(doc.read_text())
    ]


def _is_group(command) -> bool:
    return hasattr(command, "commands")


@cache
def _root():
    return typer.main.get_command(app)


def _resolve(line: str) -> tuple[list, object]:
    """The subcommand path a doc line names, and its click command."""
    words = line.split()[1:]
    path, command = [], _root()
    while _is_group(command) and words and words[0] in command.commands:
        path.append(words[0])
        command = command.commands[words.pop(0)]
    if _is_group(command) and words:
        # `bench sim|motion|...` names several subcommands at once
        names = words[0].split("|")
        if all(n in command.commands for n in names):
            return path + names[:1], command.commands[names[0]]
    return path, command


def _options(command) -> set[str]:
    return {o for p in command.params for o in (*p.opts, *p.secondary_opts)} | {"--help"}


def test_the_docs_show_commands():
    shown = _shown_commands()
    readme = [line for doc, line in shown if doc == "README.md"]
    assert len(readme) >= 15, readme
    assert len(shown) > len(readme)


def test_readme_overview_names_every_command():
    readme = (REPO / "README.md").read_text()
    overview = readme[readme.index("## Command line") :]
    overview = overview[: overview.index("\n## ", 3)]
    named = {tuple(_resolve(line)[0][:1]) for line in _code_lines(overview)}
    assert {(name,) for name in _root().commands} <= named


def _problems(line: str) -> list[str]:
    """What is wrong with one doc line: no such command, or options it does not take."""
    path, command = _resolve(line)
    if line.split()[1:] == ["--help"]:
        return []
    if not path or _is_group(command):
        return [f"no such command: {line}"]
    unknown = sorted(set(OPTION.findall(line)) - _options(command))
    return [f"`wastesort {' '.join(path)}` has no {o}" for o in unknown]


@pytest.mark.parametrize("doc,line", _shown_commands())
def test_every_command_line_in_the_docs_names_a_command_and_its_options(doc, line):
    assert not _problems(line), f"{doc}: {_problems(line)}"


@pytest.mark.parametrize(
    "path", sorted({tuple(_resolve(line)[0]) for _, line in _shown_commands() if _resolve(line)[0]})
)
def test_help_exits_zero_for_every_command_the_docs_show(path):
    result = CliRunner().invoke(app, [*path, "--help"])
    assert result.exit_code == 0, result.output


def test_readme_links_into_benchmarks_land_on_a_heading():
    anchors = set(_sections((REPO / "docs" / "BENCHMARKS.md").read_text()))
    links = re.findall(r"BENCHMARKS\.md#([\w-]+)", (REPO / "README.md").read_text())
    assert links
    assert not [a for a in links if a not in anchors]


def test_a_renamed_option_or_command_is_caught():
    assert _problems("wastesort run --seed 0 --out out/run") == []
    assert _problems("wastesort run --sead 0") == ["`wastesort run` has no --sead"]
    assert _problems("wastesort rum --seed 0")
    assert _problems("wastesort bench sim|motoin --json")
    assert _problems("wastesort bench sim|motion --json") == []


def _sections(markdown: str) -> dict[str, str]:
    """Each heading's anchor → the text under it, down to the next heading of any level."""
    parts = re.split(r"^(#+ .+)$", markdown, flags=re.M)
    return {_anchor(h.lstrip("#")): body for h, body in zip(parts[1::2], parts[2::2])}


def _anchor(heading: str) -> str:
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_headline_figure_in_the_readme_is_in_the_benchmarks_section_it_links():
    sections = _sections((REPO / "docs" / "BENCHMARKS.md").read_text())
    readme = (REPO / "README.md").read_text()
    links = re.findall(r"\[([^\]]+)\]\(docs/BENCHMARKS\.md#([\w-]+)\)", readme)
    assert len(links) >= 8
    for text, anchor in links:
        figures = re.findall(r"\d[\d,]*(?:\.\d+)?", text.replace("×", " "))
        assert figures, text
        shown = set(re.findall(r"\d[\d,]*(?:\.\d+)?", sections[anchor]))
        missing = [f for f in figures if f not in shown]
        assert not missing, f"README's {text!r}: {missing} not in BENCHMARKS #{anchor}"
