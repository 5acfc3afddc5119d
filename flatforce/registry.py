"""The registries of kinds (holonomic functions, reference signals) and their lazy config specs.

A kind registers itself by its YAML ``type`` tag when its class is defined
(``class Sine(Signal, tag="sine")``) and declares its config spec next to it with
:class:`lazy_spec`.  The spec, a pydantic model, is built on first use only: ``import
flatforce`` does not load pydantic, the config module does.
"""

from __future__ import annotations

from typing import ClassVar

from .errors import FlatforceError


class lazy_spec:  # noqa: N801 (used as a decorator, like property)
    """A class attribute whose value, a kind's pydantic spec, the decorated function builds on
    first access (the function imports what the spec needs itself)."""

    def __init__(self, build):
        self.build = build
        self.model = None
        self.__doc__ = build.__doc__

    def __get__(self, obj, cls=None):
        if self.model is None:
            self.model = self.build()
        return self.model


class Registry(dict):
    """YAML ``type`` tag → class, in the order the kinds were defined."""

    def __init__(self, what: str):
        super().__init__()
        self.what = what

    def register(self, tag: str, cls: type) -> None:
        if tag in self:
            raise FlatforceError(f"{self.what} kind {tag!r} is registered twice ({self[tag].__name__}, {cls.__name__})")
        if not any(isinstance(vars(c).get("Spec"), lazy_spec) or isinstance(vars(c).get("Spec"), type) for c in cls.__mro__):
            raise FlatforceError(f"{self.what} kind {tag!r} ({cls.__name__}) declares no Spec")
        self[tag] = cls

    def from_spec(self, spec):
        """The object a validated spec describes (its kind's ``from_spec``)."""
        return self[spec.type].from_spec(spec)


class Kind:
    """Base of registered kinds: a subclass defined with ``tag=`` registers itself in the
    ``registry`` its base names."""

    registry: ClassVar[Registry]
    tag: ClassVar[str | None] = None
    Spec: ClassVar[type | None] = None
    #: spec keys that are no constructor arguments (applied after construction, if at all)
    spec_only: ClassVar[frozenset] = frozenset({"type"})

    def __init_subclass__(cls, tag: str | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.tag = tag
        if tag is not None:
            cls.registry.register(tag, cls)

    @classmethod
    def from_spec(cls, spec):
        """The object a validated config spec describes: by default the spec's keys but
        ``type`` as keyword arguments (a nested spec with a ``build()``, such as a contact,
        passed built)."""
        def value(x):
            return x.build() if hasattr(x, "build") and callable(x.build) else x

        return cls(**{k: value(getattr(spec, k)) for k in type(spec).model_fields if k not in cls.spec_only})
