"""The README and the pages under docs/ stay true: links and anchors resolve, the repository paths they name exist,
every command they show parses with the command line (or names a script, module or test that exists) and every
Python block compiles and imports what it names. The four user stories themselves run in test_user_stories.py.
Notes other helpers leave in docs/_incoming/ are not pages and are not checked."""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import importlib.util
import io
import re
import runpy
import shlex
import sys
from pathlib import Path
from unittest import mock

import pytest

from amateur_drawings.cli.main import build_parser
from shell_blocks import shell_commands

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md"] + sorted(path for path in (REPO / "docs").rglob("*.md")
                                      if "_incoming" not in path.relative_to(REPO / "docs").parts)
TOP_FOLDERS = ("amateur_drawings", "training", "eval", "filtering", "configs", "tests", "bench", "notebooks", "docs")
REPO_PATH = re.compile(rf"(?:{'|'.join(TOP_FOLDERS)})/[\w./-]*")
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
CLI_NAMES = ("amateur-drawings", ".venv/bin/amateur-drawings")


def page_id(path: Path) -> str:
    return str(path.relative_to(REPO))


def prose(text: str) -> str:
    """The page without its fenced blocks."""
    return FENCE.sub("", text)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped (``_`` and ``-`` kept), spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    return {slug(line.lstrip("#")) for line in prose(path.read_text(encoding="utf-8")).splitlines()
            if line.startswith("#")}


def simple_commands(line: str) -> list[list[str]]:
    """One shell line split at ``&&``, ``;`` and ``|`` into argument lists (comments and heredoc bodies dropped)."""
    parts = re.split(r"\s(?:&&|;|\|)\s", line.split("<<")[0])
    return [argv for argv in (shlex.split(part, comments=True) for part in parts) if argv]


def optional_groups(command: str) -> tuple[str, list[str]]:
    """``cmd A [--x 1] [--y]`` -> (``cmd A``, [``--x 1``, ``--y``]): the bare command and its bracketed options."""
    groups: list[str] = []
    while True:
        match = re.search(r"\s\[([^\[\]]*)\]", command)
        if not match:
            return re.sub(r"\s+", " ", command).strip(), groups
        groups.append(match.group(1))
        command = command[:match.start()] + command[match.end():]


def parser_problem(parser: argparse.ArgumentParser, argv: list[str]) -> str | None:
    """None if ``parser`` accepts ``argv``, else argparse's message."""
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(argv)
    except SystemExit:
        return errors.getvalue().strip().splitlines()[-1] if errors.getvalue().strip() else "exits"
    return None


def cli_problem(argv: list[str]) -> str | None:
    """None if the command line accepts ``argv``, else argparse's message."""
    return parser_problem(build_parser(), argv)


class _ParserBuilt(BaseException):
    """Raised in place of parsing, to stop a script once it has built its parser."""


@functools.cache
def script_parser(script: Path) -> argparse.ArgumentParser:
    """The parser a script builds when run as ``python script`` (whatever it imports its arguments from): the
    script runs as ``__main__`` up to its first ``parse_args``, which hands the parser back instead of parsing."""
    def stop(parser, *args, **kwargs):
        raise _ParserBuilt(parser)

    saved_path, saved_argv = sys.path[:], sys.argv[:]
    sys.path.insert(0, str(script.parent))
    sys.argv = [str(script)]
    try:
        with mock.patch.object(argparse.ArgumentParser, "parse_args", stop), \
                mock.patch.object(argparse.ArgumentParser, "parse_known_args", stop):
            runpy.run_path(str(script), run_name="__main__")
    except _ParserBuilt as built:
        return built.args[0]
    finally:
        sys.path[:], sys.argv[:] = saved_path, saved_argv
    raise AssertionError(f"{script} builds an ArgumentParser but never parses with it")


def command_problems(line: str) -> list[str]:
    problems = []
    bare, groups = optional_groups(line)
    variants = [bare] + [f"{bare} {group}" for group in groups if "|" not in group]
    for variant in variants:
        for argv in simple_commands(variant):
            problem = argv_problem(argv)
            if problem:
                problems.append(f"{shlex.join(argv)}: {problem}")
    return problems


def argv_problem(argv: list[str]) -> str | None:
    for token in argv:
        if REPO_PATH.fullmatch(token) and not re.search(r"[*{}<>]|\.\.\.", token) and not (REPO / token).exists():
            return f"{token} does not exist"
    name = argv[0]
    if name in CLI_NAMES:
        return cli_problem(argv[1:])
    if name == "torchrun":
        main = argv.index("amateur_drawings.cli.main")
        return cli_problem(argv[main + 1:])
    if name in ("python", "python3") and argv[1:2] == ["-m"]:
        module = argv[2]
        if module == "pytest":
            return argv_problem(["pytest", *argv[3:]])
        return None if importlib.util.find_spec(module) else f"no module {module}"
    if name in ("python", "python3") and len(argv) > 1 and argv[1].endswith(".py"):
        script = REPO / argv[1]
        if not script.is_file():
            return f"no script {argv[1]}"
        if "ArgumentParser(" not in script.read_text(encoding="utf-8"):
            return f"{argv[1]} takes no arguments {argv[2:]}" if argv[2:] else None
        return parser_problem(script_parser(script), argv[2:])
    if name == "pytest":
        missing = [path for path in argv[1:] if not path.startswith("-") and "/" in path and not (REPO / path).exists()]
        return f"no test {missing}" if missing else None
    return None


def fenced(language: str) -> list[tuple[str, str]]:
    return [(page_id(page), match.group(2)) for page in PAGES
            for match in FENCE.finditer(page.read_text(encoding="utf-8")) if match.group(1) == language]


def test_the_readme_is_a_door_with_the_two_set_up_commands():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    set_up = FENCE.search(text).group(2).splitlines()
    assert set_up == ['python3.11 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/amateur-drawings '
                      'quickstart', ".venv/bin/python -m pytest -n 2 -q"]
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    assert 'python3.11 -m venv .venv' in ci and '.venv/bin/pip install -e ".[test]"' in ci
    assert ".venv/bin/python -m pytest -n 2 -q" in ci


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_links_and_anchors_resolve(page):
    text = prose(page.read_text(encoding="utf-8"))
    broken = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue  # nothing here fetches; external links are not followed
        file_part, _, anchor = target.partition("#")
        destination = (page.parent / file_part).resolve() if file_part else page
        if not destination.exists():
            broken.append(target)
        elif anchor and destination.suffix == ".md" and anchor not in anchors(destination):
            broken.append(target)
    assert not broken, f"{page_id(page)}: broken links {broken}"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_named_repository_paths_exist(page):
    missing = []
    for span in re.findall(r"`([^`\n]+)`", prose(page.read_text(encoding="utf-8"))):
        path, _, name = span.partition(": ")
        if not REPO_PATH.fullmatch(path) or re.search(r"[*{}<>]|\.\.\.", path):
            continue
        if not (REPO / path).exists():
            missing.append(path)
        elif re.fullmatch(r"\w+", name) and (REPO / path).is_file() and name not in (REPO / path).read_text():
            missing.append(span)
    assert not missing, f"{page_id(page)}: {missing}"


def test_every_command_shown_parses():
    problems = [f"{page}: {problem}" for page, block in fenced("bash") for line in shell_commands(block)
                for problem in command_problems(line)]
    assert not problems, "\n".join(problems)


def test_every_python_block_compiles_and_its_imports_exist():
    problems = []
    for page, block in fenced("python"):
        compile(block, page, "exec")
        for module, names in re.findall(r"^from ([\w.]+) import ([\w, ]+)$", block, re.M):
            imported = importlib.import_module(module)
            problems += [f"{page}: {module}.{name}" for name in re.split(r",\s*", names.strip())
                         if not hasattr(imported, name.split(" as ")[0])]
    assert not problems, problems


def test_pages_cite_no_issue_numbers():
    cited = [(page_id(page), match) for page in PAGES
             for match in re.findall(r"\bissues? \d+|(?<![\w&])#\d+\b", page.read_text(encoding="utf-8"))]
    assert not cited, cited


def test_the_architecture_page_names_every_folder():
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    folders = [f"amateur_drawings/{path.parent.name}/" for path in sorted((REPO / "amateur_drawings").glob("*/__init__.py"))]
    folders += [f"{name}/" for name in ("training", "eval", "filtering")]
    assert [folder for folder in folders if f"`{folder}`" not in text] == []


def test_the_key_reference_lists_each_configs_top_level_keys():
    text = (REPO / "docs" / "configs.md").read_text(encoding="utf-8")
    sections = re.findall(r"^### [^\n]*\(`([\w.]+)`\)\n(.*?)(?=^#|\Z)", text, re.S | re.M)
    assert len(sections) >= 8
    for model_path, body in sections:
        module, _, name = model_path.rpartition(".")
        model = getattr(importlib.import_module(module), name)
        listed = re.findall(r"^\| `(\w+)` \|", body, re.M)
        assert listed == list(model.model_fields), f"docs/configs.md, {model_path}: {listed}"


def test_the_command_line_page_lists_every_command():
    commands = [line.split(": ")[0].removeprefix("amateur-drawings ") for line in
                (REPO / "tests" / "amateur_drawings" / "cli_commands.txt").read_text(encoding="utf-8").splitlines() if line]
    text = (REPO / "docs" / "cli.md").read_text(encoding="utf-8")
    assert [command for command in commands if f"| `{command}` |" not in text] == []


def test_a_scripts_options_are_checked_against_the_parser_it_builds():
    # bench_curation.py takes its stream options from bench/_filter_common.py: they are not in its own source
    assert command_problems("python bench/bench_curation.py --num 5 --long-side-px 64 --set a=1 b=2") == []
    assert "--no-such" in command_problems("python bench/bench_curation.py --no-such 1")[0]
    assert "invalid int" in command_problems("python bench/bench_curation.py --num many")[0]
    assert "takes no arguments" in command_problems("python docs/skirt_figure.py --seed 1")[0]


def test_the_benchmarks_page_names_every_bench_script():
    text = (REPO / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    scripts = [f"bench/{path.name}" for path in sorted((REPO / "bench").glob("*.py")) if not path.name.startswith("_")]
    assert [script for script in scripts if f"`{script}`" not in text] == []
