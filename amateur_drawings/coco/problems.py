"""What validation finds: one :class:`Problem` per bad field, located like ``annotations[123].keypoints``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One problem in one record.

    ``section`` is ``"images"``, ``"annotations"``, ``"categories"`` or ``"file"``; ``index`` is the record's
    position in that list of the source file (``None`` for whole-file problems); ``record_id`` its ``id`` when known.
    """

    section: str
    index: int | None
    field: str
    message: str
    record_id: int | None = None

    @property
    def location(self) -> str:
        where = self.section if self.index is None else f"{self.section}[{self.index}]"
        return f"{where}.{self.field}" if self.field else where

    def __str__(self) -> str:
        suffix = f" (id {self.record_id})" if self.record_id is not None else ""
        return f"{self.location}: {self.message}{suffix}"

    def to_dict(self) -> dict:
        return {
            "location": self.location,
            "section": self.section,
            "index": self.index,
            "field": self.field,
            "record_id": self.record_id,
            "message": self.message,
        }


def format_problems(source: str, problems: list[Problem], limit: int = 50) -> str:
    """A readable multi-line summary: the count, then one line per problem (the first ``limit``)."""
    lines = [f"{source}: {len(problems)} problem(s)"]
    lines += [f"  {problem}" for problem in problems[:limit]]
    if len(problems) > limit:
        lines.append(f"  ... and {len(problems) - limit} more (run in lenient mode to write the full report)")
    return "\n".join(lines)
