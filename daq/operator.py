"""Who performs the operator steps a protocol asks for: a person at a terminal, nobody
(``--yes``: go on at once), or the simulated bench's world. The engine only calls
``perform``; it never calls simulator methods by name."""
from __future__ import annotations

from typing import Protocol

from .errors import RunFailed


class Operator(Protocol):
    def perform(self, message: str, action: str | None, params: dict) -> None: ...


class TerminalOperator:
    """A person: the step is printed and the run waits for Enter."""

    def perform(self, message: str, action: str | None, params: dict) -> None:
        try:
            input(f"[operator] {message} - press Enter when done ")
        except EOFError:
            raise RunFailed(f"operator step needs an answer but stdin is closed: {message}") from None


class AutoOperator:
    """``--yes``: every step is taken as done at once."""

    def perform(self, message: str, action: str | None, params: dict) -> None:
        return None


class SimulatedOperator:
    """The simulated bench performs the action itself (dispense, hang a mass, release)."""

    def __init__(self, bench):
        self.bench = bench

    def perform(self, message: str, action: str | None, params: dict) -> None:
        if action:
            self.bench.act(action, **params)


class WorldOperator:
    """A served simulated bench's world performs the action (over its ``simulated-world``
    link), as the in-process bench's does."""

    def __init__(self, world):
        self.world = world

    def perform(self, message: str, action: str | None, params: dict) -> None:
        if action:
            self.world.perform(action, params)
