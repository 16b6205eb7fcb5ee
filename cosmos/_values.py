"""Immutable value classes: frozen dataclasses, cheaper to define and to make.

The syntax tree, the plan and the source locations are many small immutable records. As
frozen dataclasses, defining their 59 classes took 0.05-0.1 s of `cosmos check`'s start-up
(``dataclasses`` writes and compiles five or six functions per class, and makes each class
twice for its slots), and each record cost three ``object.__setattr__`` calls a field to
make. :func:`value_class` makes the same kind of class (fields from the annotations, in
order, with their defaults and those of its bases; ``__slots__``; equality, hashing and a
repr by value; ``__match_args__``; assignment refused with
:class:`dataclasses.FrozenInstanceError`) with one small compiled ``__init__``, which stores
each field through its slot's descriptor. The other methods are shared by every class.
"""

from __future__ import annotations

from dataclasses import FrozenInstanceError
from typing import Any, TypeVar, dataclass_transform

C = TypeVar("C", bound=type)


def _values(self: Any) -> tuple[Any, ...]:
    return tuple([getattr(self, name) for name in self.__match_args__])


def _eq(self: Any, other: object) -> bool:
    if type(other) is not type(self):
        return NotImplemented
    return _values(self) == _values(other)


def _hash(self: Any) -> int:
    return hash((type(self), _values(self)))


def _repr(self: Any) -> str:
    fields = ", ".join(f"{name}={getattr(self, name)!r}" for name in self.__match_args__)
    return f"{type(self).__qualname__}({fields})"


def _reduce(self: Any) -> tuple[type, tuple[Any, ...]]:
    return type(self), _values(self)  # (copy and pickle make it anew through __init__)


def _refuse(self: Any, name: str, *value: object) -> None:
    raise FrozenInstanceError(f"cannot assign to field {name!r}")


@dataclass_transform(eq_default=True)
def value_class(cls: C) -> C:
    """The class ``cls`` made an immutable value class (see the module's description).

    Its fields are its annotations (none may be a ClassVar), after those of its value-class
    bases; a field with a default must not come before one without, as in a dataclass.
    """
    own = tuple(cls.__dict__.get("__annotations__", {}))
    inherited: tuple[str, ...] = getattr(cls, "__match_args__", ())
    fields = inherited + own
    defaults = dict(getattr(cls, "__value_defaults__", {}))
    defaults.update({name: cls.__dict__[name] for name in own if name in cls.__dict__})
    namespace = {key: value for key, value in cls.__dict__.items()
                 if key not in defaults and key not in ("__dict__", "__weakref__")}
    namespace.update(__slots__=own, __match_args__=fields, __value_defaults__=defaults,
                     __eq__=_eq, __hash__=_hash, __repr__=_repr, __reduce__=_reduce,
                     __setattr__=_refuse, __delattr__=_refuse)
    made = type(cls)(cls.__name__, cls.__bases__, namespace)
    setters = {f"_{i}": getattr(made, name).__set__ for i, name in enumerate(fields)}
    setters.update({f"_d{i}": defaults[name] for i, name in enumerate(fields)
                    if name in defaults})
    arguments = ", ".join(f"{name}=_d{i}" if name in defaults else name
                          for i, name in enumerate(fields))
    body = "".join(f"\n    _{i}(self, {name})" for i, name in enumerate(fields)) or "\n    pass"
    exec(f"def __init__(self, {arguments}):{body}", setters)  # noqa: S102 (our own fields)
    init = setters["__init__"]
    init.__qualname__ = f"{made.__qualname__}.__init__"
    type.__setattr__(made, "__init__", init)
    return made  # type: ignore[return-value]
