"""The scenario files that ship with the package, found by name from any directory.

The repository's top-level ``scenarios/`` ships inside the package as
``sbamp_twin/scenarios`` (a data-only package mapped onto it, like ``models/``; see
pyproject.toml), so after ``pip install sbamp-twin`` ``sbamp-twin run straightaway`` runs
``scenarios/straightaway.yaml`` without a checkout. A path to an existing file always
wins over a built-in name.
"""

from __future__ import annotations

from pathlib import Path

SUFFIX = ".yaml"


def scenarios_dir() -> Path:
    """The shipped ``sbamp_twin/scenarios`` of an installed package; in a source checkout
    or an editable install, the repository's ``scenarios/`` itself."""
    package = Path(__file__).resolve().parent
    shipped = package / "scenarios"
    return shipped if shipped.is_dir() else package.parent / "scenarios"


def list_scenarios() -> list[str]:
    """The built-in scenarios' names (file names without ``.yaml``), sorted."""
    folder = scenarios_dir()
    if not folder.is_dir():
        return []
    return sorted(p.stem for p in folder.glob(f"*{SUFFIX}") if p.is_file())


def resolve_scenario(path: str | Path) -> Path:
    """``path`` itself if it names a file (or has a directory part); else the built-in
    scenario of that name (``straightaway`` or ``straightaway.yaml``) if there is one;
    else ``path`` unchanged, for the caller's "not found" error."""
    given = Path(path)
    if given.is_file() or given.parent != Path(".") or given.name in ("", ".", ".."):
        return given
    name = given.name if given.suffix == SUFFIX else given.name + SUFFIX
    builtin = scenarios_dir() / name
    return builtin if builtin.is_file() else given


def not_found_hint(path: str | Path) -> str:
    """What to add to "scenario file not found" when ``path`` could have been a name."""
    return "" if Path(path).parent != Path(".") else (
        " (nor a built-in scenario: `sbamp-twin scenarios` lists them)")


__all__ = ["list_scenarios", "not_found_hint", "resolve_scenario", "scenarios_dir"]
