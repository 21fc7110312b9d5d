"""`array_dataclass`: chex.dataclass(frozen=True) as the type checker should see it.

chex.dataclass makes a frozen dataclass that is also a JAX pytree, with a `replace` method. mypy
does not know that decorator, so under TYPE_CHECKING it sees a `dataclass_transform` (a frozen
dataclass), and each class declares `replace` for it (see tree.Tree). At run time nothing changes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

import chex

T = TypeVar("T")

if TYPE_CHECKING:
    from typing import dataclass_transform

    @dataclass_transform(frozen_default=True)
    def array_dataclass(cls: type[T]) -> type[T]: ...

else:
    array_dataclass = chex.dataclass(frozen=True)
