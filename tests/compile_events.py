"""What numba compiles while a block runs, for the tests of what is compiled once."""

from __future__ import annotations

from numba.core import event


class CompileEvents(event.Listener):
    """The functions numba compiles while it listens, by qualified name (a load from its
    cache is no compile); ``with CompileEvents() as compiled:`` listens for the block."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def on_start(self, happening):
        self.names.append(happening.data["dispatcher"].py_func.__qualname__)

    def on_end(self, happening):
        pass

    def __enter__(self) -> CompileEvents:
        event.register("numba:compile", self)
        return self

    def __exit__(self, *exc: object) -> None:
        event.unregister("numba:compile", self)
