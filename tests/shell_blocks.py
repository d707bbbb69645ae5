"""The commands of a ```bash block in the docs, as the story and docs tests read them."""

from __future__ import annotations

import re


def shell_commands(block: str) -> list[str]:
    """One entry per command: comment and blank lines dropped, continuation lines joined, a heredoc kept whole
    with its body (after a newline)."""
    commands: list[str] = []
    lines = iter(block.splitlines())
    for line in lines:
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        while line.endswith("\\"):
            line = line[:-1] + " " + next(lines).strip()
        heredoc = re.search(r"<<'?(\w+)'?", line)
        if heredoc:
            body = []
            for next_line in lines:
                body.append(next_line)
                if next_line == heredoc.group(1):
                    break
            line = line + "\n" + "\n".join(body)
        commands.append(line)
    return commands
