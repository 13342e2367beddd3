"""The design result type, eqs. (31)-(34), and its storage as .npz plus a JSON manifest.

A design is a set of fuzzy (M = 32) or common (M = 1) gains for the observer-based
controller (33)-(34) and observer (32):

    U(k) = U0 + sum_j h_j (K1_j X-hat + K2_j (X-hat - X-bar_r))
    X-hat(k+1) = sum_i h_i (A-bar_i X-hat + B-bar_i (U - U0) + L_i (Y_p - C-bar_i X-hat))

for an augmented model with attack states (n = 12 + 5(d+1)) or without (n = 12).
U0 = [m g, 0, 0, 0] is the hover feed-forward of the 'trim' linearization.

Files: ``<name>.npz`` (arrays only, loaded with ``allow_pickle=False``) and
``<name>.json`` (manifest: setup hash, sha256 of the npz, versions, status, rho,
margins, timings). :func:`load_design` refuses a file whose manifest does not match
the setup or whose hash does not match its content.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from qsec.model.params import Setup

__all__ = ["ObserverBasedDesign", "save_design", "load_design", "load_certificate",
           "checked_manifest", "read_manifest", "seal_manifest", "write_manifest",
           "STATUS_VALUES", "SEAL_KEY"]

STATUS_VALUES = ("certified", "uncertified", "failed")


def _stack(arr, name, rows, cols):
    a = np.asarray(arr, dtype=float)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != (rows, cols):
        raise ValueError(f"ObserverBasedDesign.{name}: must have shape (M, {rows}, {cols}) or "
                         f"({rows}, {cols}), got {np.shape(arr)}")
    if a.shape[0] not in (1, 32) and a.shape[0] < 1:
        raise ValueError(f"ObserverBasedDesign.{name}: need at least one rule")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"ObserverBasedDesign.{name}: gains must be finite")
    a = a.copy()
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ObserverBasedDesign:
    """Gains of the observer-based tracking controller (33)-(34) and observer (32).

    Parameters
    ----------
    name : str
        Short identifier ('standin_security', 'ours_security', 'conventional', ...).
    K1, K2 : array_like, shape (M, 4, n) or (4, n)
        Controller gains (per rule j, or common when M = 1).
    L : array_like, shape (M, n, 6) or (n, 6)
        Observer gains (per rule i, or common).
    attack_states : bool
        Whether X-bar contains the smoothed attack states (n = 12 + 5(d+1)) or not (n = 12).
    lag : int
        Lag order d of the attack models the gains were designed for.
    status : {'certified', 'uncertified', 'failed'}
        'certified' only if an eigenvalue-checked certificate came with the gains.
    label : str
        Human-readable provenance, e.g. 'stand-in (ours): dlqr/dlqe at hover'.
    info : dict
        JSON-able metadata (rho, margins, weights, timings ...).
    model_setup : Setup, optional
        The setup whose models the gains were designed on: the observer's augmented models
        (25), its fuzzy bases (24) and the hover feed-forward U0 of (34) are built from it when
        the design flies (:func:`qsec.simulate`), whatever plant is flown. :func:`load_design`
        sets it to the setup whose hash the manifest names. None (a design not tied to a
        setup): the models are built from the flown setup, plant and model then agree.
    """

    name: str
    K1: np.ndarray
    K2: np.ndarray
    L: np.ndarray
    attack_states: bool
    lag: int
    status: str = "uncertified"
    label: str = ""
    info: dict = field(default_factory=dict)
    model_setup: "Setup | None" = None

    def __post_init__(self):
        from qsec.model.params import Setup   # lazy: the type module stays light
        if self.model_setup is not None and not isinstance(self.model_setup, Setup):
            raise ValueError("ObserverBasedDesign.model_setup: must be a Setup or None, got "
                             f"{type(self.model_setup).__name__}")
        n = 12 + 5 * (self.lag + 1) if self.attack_states else 12
        if int(self.lag) != self.lag or self.lag < 0:
            raise ValueError(f"ObserverBasedDesign.lag: must be an integer >= 0, got {self.lag}")
        object.__setattr__(self, "K1", _stack(self.K1, "K1", 4, n))
        object.__setattr__(self, "K2", _stack(self.K2, "K2", 4, n))
        object.__setattr__(self, "L", _stack(self.L, "L", n, 6))
        if self.K1.shape[0] != self.K2.shape[0]:
            raise ValueError("ObserverBasedDesign.K2: must have as many rules as K1")
        if self.status not in STATUS_VALUES:
            raise ValueError(f"ObserverBasedDesign.status: must be one of {STATUS_VALUES}, "
                             f"got {self.status!r}")
        if self.status == "failed":
            raise ValueError("ObserverBasedDesign.status: a failed design carries no gains; "
                             "return the failure result instead")

    @property
    def n_states(self) -> int:
        """Dimension n of the observer state X-hat."""
        return self.L.shape[1]

    @property
    def K_total(self) -> np.ndarray:
        """K-bar_j = K1_j + K2_j (the gain on X-hat, notation after (35))."""
        return self.K1 + self.K2

    def with_model(self, model_setup) -> "ObserverBasedDesign":
        """The same gains tied to ``model_setup`` (or to none, with None).

        Parameters
        ----------
        model_setup : Setup or None
            The setup the observer/controller models are built from when the design flies.

        Returns
        -------
        ObserverBasedDesign
        """
        return dataclasses.replace(self, model_setup=model_setup)


def _versions() -> dict:
    import control
    import scipy
    out = {"python": platform.python_version(), "numpy": np.__version__,
           "scipy": scipy.__version__, "control": control.__version__}
    for mod in ("cvxpy", "scs", "clarabel"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:  # pragma: no cover - optional at load time
            pass
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


SEAL_KEY = "field_sha256"
"""Manifest entry holding the sha256 of every other entry (canonical JSON), so that an edited
field of a stored manifest is named when it is loaded."""

DESIGN_KEYS = ("name", "status", "attack_states", "lag", "setup_hash", "npz_sha256")
"""Entries every design manifest must have."""


def _canonical(value) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=float).encode()


def seal_manifest(manifest: dict) -> dict:
    """``manifest`` with :data:`SEAL_KEY`: the sha256 of each other entry's canonical JSON.

    Parameters
    ----------
    manifest : dict
        JSON-able.

    Returns
    -------
    dict
        A new dict; the manifest's own values are unchanged.
    """
    body = {k: v for k, v in manifest.items() if k != SEAL_KEY}
    # round-trip first, so that the seal is over what a reader of the file will see
    body = json.loads(json.dumps(body, default=float))
    return {**body, SEAL_KEY: {k: hashlib.sha256(_canonical(v)).hexdigest()
                               for k, v in sorted(body.items())}}


def write_manifest(manifest: dict, path) -> Path:
    """Seal ``manifest`` (:func:`seal_manifest`) and write it to ``path`` as indented JSON."""
    path = Path(path)
    path.write_text(json.dumps(seal_manifest(manifest), indent=2, sort_keys=True,
                               default=float) + "\n")
    return path


def read_manifest(path, required=()) -> dict:
    """A stored JSON manifest, after checking its seal and its required entries.

    Parameters
    ----------
    path : str or Path
    required : sequence of str
        Entries that must be present.

    Returns
    -------
    dict
        The manifest without its seal.

    Raises
    ------
    ValueError
        Naming the file and the entry: a missing file, invalid JSON, a missing seal or
        entry, an entry added, removed or edited since the manifest was written.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such manifest")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{path}: a manifest must be a JSON object")
    seal = manifest.pop(SEAL_KEY, None)
    if not isinstance(seal, dict):
        raise ValueError(f"{path}: {SEAL_KEY}: missing; the manifest is not sealed")
    for key in sorted(set(seal) | set(manifest)):
        if key not in manifest:
            raise ValueError(f"{path}: {key}: removed since the manifest was written")
        if key not in seal:
            raise ValueError(f"{path}: {key}: added since the manifest was written")
        if hashlib.sha256(_canonical(manifest[key])).hexdigest() != seal[key]:
            raise ValueError(f"{path}: {key}: edited since the manifest was written")
    for key in required:
        if key not in manifest:
            raise ValueError(f"{path}: {key}: missing")
    return manifest


def checked_manifest(data_file, manifest_file, hash_key: str, required=()) -> dict:
    """The JSON manifest of a stored data file, after checking the file's sha256 against it.

    Parameters
    ----------
    data_file, manifest_file : str or Path
    hash_key : str
        Manifest entry holding the sha256 of ``data_file`` (e.g. ``'npz_sha256'``).
    required : sequence of str
        Further entries the manifest must have (:func:`read_manifest`).

    Raises
    ------
    ValueError
        If either file is missing, the manifest fails :func:`read_manifest`, or the hash
        differs (the file was changed).
    """
    data_file, manifest_file = Path(data_file), Path(manifest_file)
    if not data_file.exists() or not manifest_file.exists():
        raise ValueError(f"{data_file.with_suffix('')}: need both {data_file.name} and "
                         f"{manifest_file.name}")
    manifest = read_manifest(manifest_file, required=(hash_key, *required))
    digest = _sha256(data_file)
    if digest != manifest[hash_key]:
        raise ValueError(f"{data_file}: sha256 {digest[:12]}... does not match the manifest's "
                         f"{str(manifest[hash_key])[:12]}...; the file was changed")
    return manifest


def save_design(design: ObserverBasedDesign, path, setup, manifest_extra: dict | None = None) -> Path:
    """Write ``path.npz`` and ``path.json`` (manifest). Returns the manifest path.

    Parameters
    ----------
    design : ObserverBasedDesign
    path : str or Path
        Without suffix, e.g. ``data/gains/ours_security``.
    setup : Setup
        The setup the design belongs to (its hash goes into the manifest, and names the
        design's model setup: :func:`load_design` ties the loaded design to it).
    manifest_extra : dict, optional
        Solver, timings ... (JSON-able).

    Raises
    ------
    ValueError
        If ``design.model_setup`` is set and is not ``setup`` (by hash).
    """
    if design.model_setup is not None and design.model_setup.hash() != setup.hash():
        raise ValueError(f"ObserverBasedDesign.model_setup: the design was made on setup "
                         f"{design.model_setup.hash()[:12]}..., it cannot be stored for setup "
                         f"{setup.hash()[:12]}... (the manifest's setup hash names its model)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    npz = path.with_suffix(".npz")
    np.savez(npz, K1=design.K1, K2=design.K2, L=design.L)
    manifest = {
        "name": design.name, "label": design.label, "status": design.status,
        "attack_states": bool(design.attack_states), "lag": int(design.lag),
        "rules": {"K": int(design.K1.shape[0]), "L": int(design.L.shape[0])},
        "setup_hash": setup.hash(), "npz_sha256": _sha256(npz), "versions": _versions(),
        "info": design.info,
    }
    if manifest_extra:
        manifest.update(manifest_extra)
    return write_manifest(manifest, path.with_suffix(".json"))


def load_design(path, setup, check_setup: bool = True) -> ObserverBasedDesign:
    """Load a design stored by :func:`save_design`, checking its manifest.

    Parameters
    ----------
    path : str or Path
        Without suffix, e.g. ``data/gains/ours_security``.
    setup : Setup
        The setup the design was made for: its hash must be the manifest's ``setup_hash``.
    check_setup : bool
        Refuse a design stored for another setup (default). With False such a design loads
        too, but without a model setup.

    Returns
    -------
    ObserverBasedDesign
        With ``model_setup = setup`` when the manifest's ``setup_hash`` is ``setup.hash()``
        (the manifest names the setup the gains were designed on by its hash), so that
        ``qsec.simulate(other_plant, design)`` flies ``other_plant`` with the design's own
        models; ``model_setup = None`` otherwise (``check_setup=False`` and another hash).

    Raises
    ------
    ValueError
        If the manifest is missing, the npz hash does not match its content, or the
        manifest's setup hash differs from ``setup.hash()`` (with ``check_setup``).
    """
    path = Path(path)
    npz, js = path.with_suffix(".npz"), path.with_suffix(".json")
    manifest = checked_manifest(npz, js, "npz_sha256", required=DESIGN_KEYS)
    same_setup = manifest["setup_hash"] == setup.hash()
    if check_setup and not same_setup:
        raise ValueError(f"{js}: stored for setup {str(manifest['setup_hash'])[:12]}..., "
                         f"current setup is {setup.hash()[:12]}...; recompute the design "
                         "(qsec design) or load with the setup it was made for")
    with np.load(npz, allow_pickle=False) as data:
        arrays = {k: data[k] for k in ("K1", "K2", "L")}
    return ObserverBasedDesign(name=manifest["name"], attack_states=manifest["attack_states"],
                               lag=manifest["lag"], status=manifest["status"],
                               label=manifest.get("label", ""), info=manifest.get("info", {}),
                               model_setup=setup if same_setup else None, **arrays)


def load_certificate(path) -> tuple[np.ndarray, float]:
    """The stored certificate (P, rho) of a design, checked against the design's manifest.

    Parameters
    ----------
    path : str or Path
        The design without suffix, e.g. ``data/gains/ours_security``; the certificate is
        the manifest's ``certificate_file`` beside it.

    Returns
    -------
    P : ndarray
    rho : float

    Raises
    ------
    ValueError
        If the design has no certificate, or the file's sha256 differs from the manifest's
        ``certificate_sha256``, or the stored rho differs from the manifest's.
    """
    path = Path(path)
    js = path.with_suffix(".json")
    manifest = read_manifest(js, required=DESIGN_KEYS)
    if manifest.get("certificate_file") is None:
        raise ValueError(f"{js}: certificate_file: missing; the design has no certificate")
    cert = path.parent / manifest["certificate_file"]
    if not cert.exists():
        raise ValueError(f"{cert}: no such certificate (named by {js.name})")
    digest = _sha256(cert)
    if digest != manifest.get("certificate_sha256"):
        raise ValueError(f"{cert}: sha256 {digest[:12]}... does not match the manifest's "
                         f"{str(manifest.get('certificate_sha256'))[:12]}...; the file was changed")
    with np.load(cert, allow_pickle=False) as data:
        P, rho = data["P"], float(data["rho"])
    if rho != manifest.get("rho"):
        raise ValueError(f"{cert}: rho {rho!r} differs from the manifest's {manifest.get('rho')!r}")
    return P, rho
