"""The base of every typed configuration: strict, frozen, finite, no unknown fields.

Every module's config (``planning/config.py``, ``controllers/config.py``, ...) and the
scenario file's sections derive from ``ConfigModel``: a number must be a number (not
``true`` or ``"1.5"``), finite unless a field says otherwise, and in its physical range
(``Field(gt=..., le=...)``); an unknown field is an error. YAML lists become tuples
through the ``Vec2`` / ``FloatTuple`` types. ``replace`` returns a validated copy (what
``dataclasses.replace`` was to the former dataclasses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar, Self

from pydantic import AfterValidator, BaseModel, ConfigDict, Strict, ValidationError, ValidationInfo

# Lists from YAML are accepted for tuples; the items stay strict (no bools, no strings).
Vec2 = Annotated[tuple[float, float], Strict(False)]
FloatTuple = Annotated[tuple[float, ...], Strict(False)]


def _resolve(path: Path, info: ValidationInfo) -> Path:
    """A relative path in a file is relative to that file: ``base_dir`` of the context."""
    base = (info.context or {}).get("base_dir")
    path = path.expanduser()
    return path if base is None or path.is_absolute() else Path(base) / path


# A path written as text in a file; relative to the file when loaded from one.
FilePath = Annotated[Path, Strict(False), AfterValidator(_resolve)]


class ConfigModel(BaseModel):
    """A frozen, strictly typed configuration; see the module docstring."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, strict=True, allow_inf_nan=False,
        validate_default=False, use_attribute_docstrings=True,
    )

    # A tree whose sections share values names them here (see ``Shared``, ``Mirror``).
    shared_values: ClassVar[tuple[Shared, ...]] = ()
    mirrored_sections: ClassVar[tuple[Mirror, ...]] = ()
    # Sections a tree derives from another source (a scenario's ``car`` from its profile):
    # dropped with the derived places, so a copy derives them again.
    derived_sections: ClassVar[tuple[str, ...]] = ()

    def replace(self, **changes: Any) -> Self:
        """A validated copy with ``changes`` applied (nested configs as dicts or models).

        In a tree with shared values, changing one at any of its places changes it at all.
        """
        return type(self).model_validate(self.replaced_data(**changes))

    def replaced_data(self, **changes: Any) -> dict[str, Any]:
        """The input ``replace`` validates: this config's fields (derived places dropped,
        so the canonical value of a shared one wins) updated with ``changes``."""
        data: dict[str, Any] = {name: getattr(self, name) for name in type(self).model_fields}
        if self.shared_values or self.mirrored_sections or self.derived_sections:
            data = self.model_dump()
            for path in (*derived_paths(self.shared_values, self.mirrored_sections),
                         *self.derived_sections):
                drop_path(data, path)
        data.update(changes)
        return data


# -- values several modules share ---------------------------------------------------------
@dataclass(frozen=True)
class Shared:
    """One value that several modules read, stated in at most one way.

    ``places`` are dotted paths into a config tree with the factor of each to the first
    (the canonical place): ``("car.width", 1.0), ("grid.car_half_width", 0.5)``. A tree
    may state the value at any of its places; every stated value must agree, and the agreed
    value is then written to every place, so two modules can never disagree.
    """

    what: str
    places: tuple[tuple[str, float], ...]

    @property
    def canonical(self) -> str:
        return self.places[0][0]


@dataclass(frozen=True)
class Mirror:
    """A nested config that must equal a whole section (``controller.ackermann`` is the
    ``ackermann`` section): derived from it, and if stated, equal to it."""

    path: str
    source: str
    model: type[BaseModel]


_MISSING = object()


def plain(node: Any) -> Any:
    """Configs as nested dicts of the fields they *state* (``model_fields_set``)."""
    if isinstance(node, BaseModel):
        return {k: plain(getattr(node, k)) for k in node.model_fields_set}
    if isinstance(node, dict):
        return {k: plain(v) for k, v in node.items()}
    return node


def get_path(data: Any, path: str) -> Any:
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _put_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Write ``value`` at ``path``; a missing top-level section is created, a missing
    deeper parent (an optional nested config left at None) is not."""
    parts = path.split(".")
    node = data
    for depth, part in enumerate(parts[:-1]):
        child = node.get(part, _MISSING)
        if child is _MISSING and depth == 0:
            child = node[part] = {}
        if not isinstance(child, dict):
            return
        node = child
    node[parts[-1]] = value


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def unify(data: Any, shared: tuple[Shared, ...], mirrors: tuple[Mirror, ...] = ()) -> Any:
    """The raw input of a config tree with every shared value written to all its places.

    Raises ValueError naming both fields when two stated values disagree. Values that are
    not finite numbers are left alone (validation then names the field).
    """
    if not isinstance(data, dict):
        return data
    data = plain(data)
    for s in shared:
        stated = [(p, f, v) for p, f in s.places if (v := get_path(data, p)) is not _MISSING]
        if not stated or not all(_is_number(v) for _, _, v in stated):
            continue
        p0, f0, v0 = stated[0]
        for p, f, v in stated[1:]:
            if v / f != v0 / f0:
                raise ValueError(
                    f"fields '{p0}' ({v0:g}) and '{p}' ({v:g}) disagree: {s.what} is one "
                    f"value, state it once (as '{s.canonical}')")
        value = v0 / f0
        for p, f in s.places:
            _put_path(data, p, value * f)
    for m in mirrors:
        source = get_path(data, m.source)
        source = {} if source is _MISSING or source is None else source
        stated = get_path(data, m.path)
        if stated is not _MISSING and stated is not None:
            try:
                same = m.model.model_validate(stated) == m.model.model_validate(source)
            except ValidationError:
                same = True  # validation of the tree names the bad field
            if not same:
                raise ValueError(f"fields '{m.path}' and '{m.source}' disagree: state it "
                                 f"once (as '{m.source}')")
        _put_path(data, m.path, source)
    return data


def derived_paths(shared: tuple[Shared, ...], mirrors: tuple[Mirror, ...] = ()) -> list[str]:
    """Every place a tree derives (all but the canonical ones)."""
    return [p for s in shared for p, _ in s.places[1:]] + [m.path for m in mirrors]


def drop_path(data: dict[str, Any], path: str) -> None:
    parts = path.split(".")
    node: Any = data
    for part in parts[:-1]:
        node = node.get(part) if isinstance(node, dict) else None
    if isinstance(node, dict):
        node.pop(parts[-1], None)
