"""A planted bug: a copy of a function with one piece of its source text replaced.

The shortcut tests (span solver, diamond test) plant a plausible mistake in a copy of the
function's own source and check that their comparison catches it: passing is not evidence,
a planted bug caught is."""

from __future__ import annotations

import inspect
import textwrap
from types import ModuleType
from typing import Any, Callable


def planted_copy(owner: ModuleType | type, name: str, old: str, new: str) -> Callable[..., Any]:
    """``owner.name`` (a module's function or a class's method) compiled again from its source
    with ``old`` (which must occur exactly once) replaced by ``new``, in its module's namespace."""
    function = getattr(owner, name)
    module = inspect.getmodule(function)
    assert module is not None
    src = textwrap.dedent(inspect.getsource(function))
    assert src.count(old) == 1, f"{old!r} is not once in {module.__name__}.{name}"
    namespace = dict(vars(module))
    exec(compile(src.replace(old, new), module.__file__ or name, "exec"), namespace)
    return namespace[name]
