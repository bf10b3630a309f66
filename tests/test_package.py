"""The flat public API."""

from __future__ import annotations

import pytest

import sbamp_twin


def test_public_names_resolve() -> None:
    for name in sbamp_twin.__all__:
        assert getattr(sbamp_twin, name) is not None, name


def test_unknown_attribute_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError):
        sbamp_twin.no_such_thing  # noqa: B018
