"""Setups on the command line: ``--set FIELD=VALUE``, ``--name``, a stored design's setup.

``--set`` takes one :meth:`~qsec.model.params.Setup.with_changes` field and one value, in the
syntax of ``qsec sweep --grid`` (``quadrotor__mass=2.2``, ``network__downlink_delay_bounds=0:3``).
``qsec design`` records a design's setup as ``setup_changes`` (the fields that differ from
:func:`~qsec.model.params.paper_setup`) in its sealed manifest, so ``qsec simulate --design
NAME`` and ``qsec sweep --design NAME`` fly it on that setup (its ``setup_hash`` checked on
load). A shipped name (``ours_security``, ...) stores only the setup it ships with.
"""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

import numpy as np

__all__ = ["parse_sets", "apply_sets", "setup_changes", "design_setup", "record_setup",
           "checked_design_name", "shipped_setup_hash", "SHIPPED_DESIGNS", "STANDIN_DESIGN",
           "parse_value", "describe_setup", "load_cli_design", "with_lag"]

SHIPPED_DESIGNS = ("ours_security", "conventional", "ours_lmi", "conventional_pdc", "ours_pdc",
                   "ours_yaw", "ours_yaw_observer", "standin", "standin_security")
"""Names of the package's designs; each stores only the setup it ships with."""

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_REPO_GAINS = Path(__file__).resolve().parents[2] / "data" / "gains"


def parse_sets(items) -> dict:
    """``["field=value", ...]`` of ``--set`` to ``{field: value}`` (the grid's value syntax).

    Parameters
    ----------
    items : list of str or None

    Returns
    -------
    dict

    Raises
    ------
    ValueError
        Naming the ``--set`` item: no ``=``, a field given twice, or several values.

    Examples
    --------
    >>> parse_sets(["quadrotor__mass=2.2", "network__downlink_delay_bounds=0:3"])
    {'quadrotor__mass': 2.2, 'network__downlink_delay_bounds': (0, 3)}
    """
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name or not value.strip():
            raise ValueError(f"--set {item!r}: must be field=value")
        if "," in value:
            raise ValueError(f"--set {item!r}: one value per field (a grid of values is "
                             "qsec sweep --grid)")
        if name in out:
            raise ValueError(f"--set {name}: given twice")
        out[name] = parse_value(value)
    return out


def apply_sets(base, sets: dict):
    """``base.with_changes(**sets)``, its errors prefixed with ``--set``.

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> apply_sets(paper_setup(), {"quadrotor__mass": 2.2}).quadrotor.mass
    2.2
    """
    if not sets:
        return base
    try:
        return base.with_changes(**sets)
    except ValueError as exc:
        raise ValueError(f"--set: {exc}") from None


def setup_changes(setup) -> dict:
    """The ``group__field`` values (JSON-able) in which ``setup`` differs from the paper's.

    ``paper_setup().with_changes(**setup_changes(s))`` has the hash of ``s``.

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> setup_changes(paper_setup().with_changes(quadrotor__mass=2.2))
    {'quadrotor__mass': 2.2}
    >>> setup_changes(paper_setup())
    {}
    """
    from qsec.model.params import paper_setup
    paper, mine = paper_setup().to_dict(), setup.to_dict()
    changes = {}
    for group in (f.name for f in fields(setup)):
        default = {f.name: f.default for f in fields(getattr(setup, group))}
        a, b = paper[group], mine[group]
        for name in sorted(set(a) | set(b)):
            # a field left out of to_dict is at its 'omit_when' default (None)
            if a.get(name, default.get(name)) != b.get(name, default.get(name)):
                changes[f"{group}__{name}"] = b.get(name, default.get(name))
    return changes


def _known_setups():
    """Setups a manifest without ``setup_changes`` may carry: the paper's, the yaw premise's."""
    from qsec.design.yaw import YAW_POINTS
    from qsec.model.params import paper_setup
    paper = paper_setup()
    return [paper, paper.with_changes(fuzzy__yaw_points=YAW_POINTS)]


def design_setup(stem):
    """The setup the stored design ``stem`` (path without suffix) carries.

    From the manifest's ``setup_changes``, else the paper's or the yaw-premise setup, checked
    against the manifest's ``setup_hash``.

    Raises
    ------
    ValueError
        For a manifest that is not a file or fails its seal, and for a setup hash that no
        recorded or known setup has.
    """
    from qsec.gains import read_manifest
    from qsec.model.params import paper_setup
    js = Path(stem).with_suffix(".json")
    if not js.is_file():
        raise ValueError(f"{js}: " + ("is a folder, not a manifest" if js.is_dir()
                                      else "no such manifest"))
    manifest = read_manifest(js, required=("setup_hash",))
    stored = manifest["setup_hash"]
    if "setup_changes" in manifest:
        changes = manifest["setup_changes"]
        if not isinstance(changes, dict):
            raise ValueError(f"{js}: setup_changes: must be an object of group__field values")
        try:
            candidates = [paper_setup().with_changes(**changes)]
        except ValueError as exc:
            raise ValueError(f"{js}: setup_changes: {exc}") from None
    else:
        candidates = _known_setups()
    for setup in candidates:
        if setup.hash() == stored:
            return setup
    raise ValueError(f"{js}: stored for setup {str(stored)[:12]}..., which its setup_changes "
                     "do not rebuild" if "setup_changes" in manifest else
                     f"{js}: stored for setup {str(stored)[:12]}... and records no "
                     "setup_changes; load it from Python with the setup it was made for")


def record_setup(manifest_path, setup) -> Path:
    """Add ``setup_changes`` (:func:`setup_changes`) to a manifest just written, resealed.

    Raises
    ------
    ValueError
        If the manifest names another setup hash than ``setup``'s.
    """
    from qsec.gains import read_manifest, write_manifest
    manifest = read_manifest(manifest_path, required=("setup_hash",))
    if manifest["setup_hash"] != setup.hash():
        raise ValueError(f"{manifest_path}: setup_hash is not the given setup's")
    manifest["setup_changes"] = setup_changes(setup)
    return write_manifest(manifest, manifest_path)


def shipped_setup_hash(name: str) -> str | None:
    """The setup hash a shipped design ``name`` is stored with (None: not a shipped name)."""
    from qsec.gains import read_manifest
    js = _REPO_GAINS / f"{name}.json"
    if js.is_file():
        try:
            return read_manifest(js, required=("setup_hash",))["setup_hash"]
        except ValueError:
            pass
    if name in SHIPPED_DESIGNS:     # the paper's setup, or the yaw premise's for ours_yaw*
        return _known_setups()[1 if name.startswith("ours_yaw") else 0].hash()
    return None


def checked_design_name(name: str | None, default: str, setup, option: str = "--name") -> str:
    """The name a design of ``setup`` is stored under.

    Parameters
    ----------
    name : str or None
        The ``--name`` given (None: ``default``).
    default : str
        The design's own name.
    setup : Setup
    option : str

    Raises
    ------
    ValueError
        For a name that is not a plain file stem, or a shipped name with another setup.

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> checked_design_name(None, "ours_security", paper_setup())
    'ours_security'
    >>> checked_design_name("heavy", "ours_security",
    ...                     paper_setup().with_changes(quadrotor__mass=2.2))
    'heavy'
    """
    chosen = default if name is None else name
    if not _NAME.fullmatch(chosen) or chosen.endswith(".json") or chosen.endswith(".npz"):
        raise ValueError(f"{option} {chosen!r}: must be a plain file stem (letters, digits, "
                         "'_', '.', '-'; no folder, no suffix)")
    shipped = shipped_setup_hash(chosen)
    if shipped is not None and shipped != setup.hash():
        if name is None:
            raise ValueError(f"{option}: the setup differs from the one {chosen!r} ships with "
                             f"({', '.join(setup_changes(setup)) or 'another setup'}); store the "
                             "design under its own --name")
        raise ValueError(f"{option} {chosen!r}: a shipped design's name, stored only with the "
                         "setup it ships with; give another name")
    return chosen


STANDIN_DESIGN = "standin"
"""Name under which ``qsec simulate --design`` flies the stand-in of :mod:`qsec.standin`."""


def parse_value(text: str):
    """One value of ``--set``/``--grid``: int, float, true/false, a string, or ``a:b`` a tuple.

    >>> parse_value("0:2"), parse_value("2.2"), parse_value("true")
    ((0, 2), 2.2, True)
    """
    if ":" in text:            # a pair (or tuple) field: 0:2 -> (0, 2)
        return tuple(parse_value(part) for part in text.split(":"))
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text.strip()


def with_lag(setup, d: int):
    """``setup`` with attack models of lag ``d`` (Remark 5 (ii)).

    The stored coefficients are cut to d + 1 and renormalized to sum 1, or (1, 0, ..., 0)
    where there are too few.

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> with_lag(paper_setup(), 0).attacks.actuator_coefficients
    (1.0,)
    """
    if d == setup.lag:
        return setup

    def cut(base):
        coef = tuple(base[:d + 1]) if d + 1 <= len(base) else (1.0,) + (0.0,) * d
        return tuple(np.array(coef) / sum(coef))

    att = setup.attacks
    return setup.with_changes(attacks__actuator_coefficients=cut(att.actuator_coefficients),
                              attacks__sensor_coefficients=cut(att.sensor_coefficients))


def describe_setup(setup) -> str:
    """``'quadrotor__mass=2.2'``, or ``"the paper's"``: a setup by its changes."""
    return ", ".join(f"{k}={v}" for k, v in setup_changes(setup).items()) or "the paper's"


def load_cli_design(gains: Path, name: str):
    """(design, the setup it carries) of ``--design name`` in the folder ``gains``.

    Raises
    ------
    ValueError
        One line: an unknown name (listing the known ones), a manifest that is a folder or
        fails its checks, a damaged npz (:func:`qsec.gains.load_design` says which).
    """
    from qsec.gains import load_design
    from qsec.model.params import paper_setup
    if name == STANDIN_DESIGN:
        from qsec.design import standin
        setup = paper_setup()
        return standin.standin_security_design(setup).with_model(setup), setup
    stem = gains / name
    if not stem.with_suffix(".json").exists():
        known = sorted(p.stem for p in gains.glob("*.json")) + [STANDIN_DESIGN]
        raise ValueError(f"no design {name!r} in {gains} (known: {', '.join(known)})")
    setup = design_setup(stem)
    return load_design(stem, setup), setup
