"""What a dataset reader needs on disk: the files of a split that are missing, named with
how to make them, all of them at once. A leaf module: the readers and the dataset check
(``bevlab.data.check``) both use it."""

from __future__ import annotations

from pathlib import Path


def missing_files(what: str, paths: list[Path], how: str) -> str | None:
    """The problem of ``paths`` (what a dataset split needs) when some are missing: how
    many, the first few, and ``how`` to make them; None when all are there."""
    missing = [p for p in paths if not p.exists()]
    if not missing:
        return None
    return (
        f"{what}: {len(missing)} of {len(paths)} files missing (e.g. "
        f"{[str(p) for p in missing[:4]]}); {how}"
    )


def require_all(problems: list[str | None]) -> None:
    """Stop before any work with every problem found (one a line), if any."""
    found = [p for p in problems if p]
    if found:
        raise FileNotFoundError("\n".join(found))
