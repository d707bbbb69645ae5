"""Base class of every config model: unknown keys rejected, values frozen after load."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A config section. Typos fail at load time (``extra='forbid'``); configs are values (``frozen=True``)."""

    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)
