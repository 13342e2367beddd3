"""Output and input paths of the commands, checked before any work starts.

No command writes into the stored data (``data/``), the regenerated figures
(``paper_figures/``) or the package, nor over an existing file, unless ``--force`` is given;
an input folder that does not exist is an error, never a silent fallback.
"""

from __future__ import annotations

from pathlib import Path

import qsec

__all__ = ["PathError", "protected_roots", "repository_root", "inside_repository",
           "checked_output_file", "checked_output_dir", "checked_input_dir"]


class PathError(ValueError):
    """A path argument that a command refuses (reported in one line, exit status 2)."""


def protected_roots(cwd: Path | None = None) -> tuple[Path, ...]:
    """The folders no command writes into without ``--force``: the package, and ``data/`` and
    ``paper_figures/`` of its repository and of the working directory."""
    package = Path(qsec.__file__).resolve().parent
    roots = {package}
    for base in {package.parent, (Path.cwd() if cwd is None else cwd).resolve()}:
        roots.update({base / "data", base / "paper_figures"})
    return tuple(sorted(roots))


def repository_root() -> Path | None:
    """The source tree holding the package (with its ``pyproject.toml``), or None if installed."""
    root = Path(qsec.__file__).resolve().parents[1]
    return root if (root / "pyproject.toml").is_file() else None


def inside_repository(path) -> bool:
    """Whether ``path`` lies in the repository (:func:`repository_root`) or a protected root.

    Examples
    --------
    >>> inside_repository("/tmp/elsewhere")
    False
    """
    target = Path(path).expanduser().resolve()
    roots = tuple(protected_roots()) + tuple(r for r in [repository_root()] if r is not None)
    return _inside(target, roots) is not None


def _not_empty(path, option: str) -> None:
    """Refuse '' (it resolves to the working directory: never what was meant)."""
    if not str(path).strip():
        raise PathError(f"{option} {str(path)!r}: empty; give a path")


def _inside(path: Path, roots) -> Path | None:
    """The first of ``roots`` that holds ``path``, or None."""
    for root in roots:
        if path == root or root in path.parents:
            return root
    return None


def checked_output_file(path, option: str, force: bool = False) -> Path:
    """The file ``path`` of ``option`` if a command may write it, else :class:`PathError`.

    Parameters
    ----------
    path : str or Path
    option : str
        The option's name, for the message (e.g. ``'--csv'``).
    force : bool
        Allow a path inside a protected folder and an existing file.

    Returns
    -------
    Path
        The resolved path; its folder exists.
    """
    _not_empty(path, option)
    target = Path(path).expanduser().resolve()
    if target.is_dir():
        raise PathError(f"{option} {path}: is a directory, a file name is needed")
    if not target.parent.is_dir():
        raise PathError(f"{option} {path}: folder {target.parent} does not exist")
    if not force:
        root = _inside(target, protected_roots())
        if root is not None:
            raise PathError(f"{option} {path}: inside the stored {root}; "
                            "give another path or --force")
        if target.exists():
            raise PathError(f"{option} {path}: exists; give another path or --force")
    return target


def checked_output_dir(path, option: str, force: bool = False, allowed=()) -> Path:
    """A folder a command writes several files into (created if missing).

    Parameters
    ----------
    path : str or Path
    option : str
    force : bool
        Allow a protected folder.
    allowed : sequence of Path
        Folders this command exists to regenerate (e.g. ``paper_figures`` for
        ``qsec reproduce``), allowed without ``force``.

    Returns
    -------
    Path
    """
    _not_empty(path, option)
    target = Path(path).expanduser().resolve()
    if target.exists() and not target.is_dir():
        raise PathError(f"{option} {path}: is a file, a folder is needed")
    if not target.exists() and not target.parent.is_dir():
        # one level is created, not a whole tree (a typo would be made silently)
        raise PathError(f"{option} {path}: folder {target.parent} does not exist")
    allowed = {Path(a).expanduser().resolve() for a in allowed}
    if not force and target not in allowed:
        root = _inside(target, protected_roots())
        if root is not None:
            raise PathError(f"{option} {path}: inside the stored {root}; "
                            "give another folder or --force")
    return target


def checked_input_dir(path, option: str, must_contain=()) -> Path:
    """An existing folder to read from, holding ``must_contain`` (relative names).

    Returns
    -------
    Path
    """
    _not_empty(path, option)
    target = Path(path).expanduser()
    if not target.is_dir():
        raise PathError(f"{option} {path}: no such folder")
    for name in must_contain:
        if not (target / name).exists():
            raise PathError(f"{option} {path}: has no {name}")
    return target
