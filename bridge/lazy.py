"""Package namespaces that import a module only when one of its names is first used (PEP 562).

Every `hil` command builds one parser from every package's CLI, so a package `__init__` that imported its whole
contents made every node pay for all of them: `hil route` loaded matplotlib, OpenCV and cantools before its first
heartbeat. With `exports`, `from sessions import analyze` still works, and costs only sessions.analysis.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any, Callable


def exports(package: str, names: dict[str, tuple[str, ...]]) -> tuple[Callable[[str], Any], list[str]]:
    """(`__getattr__`, `__all__`) for `package`, whose public names live in the given (possibly relative) modules."""
    where = {name: module for module, members in names.items() for name in members}

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(import_module(module, package), name)

    return __getattr__, sorted(where)
