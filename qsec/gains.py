"""The design type, eqs. (31)-(34), and its sealed storage as .npz plus a JSON manifest.

A design holds fuzzy (M = 32) or common (M = 1) gains of the controller (33)-(34) and observer (32)

    U(k) = U0 + sum_j h_j (K1_j X-hat + K2_j (X-hat - X-bar_r))
    X-hat(k+1) = sum_i h_i (A-bar_i X-hat + B-bar_i (U - U0) + L_i (Y_p - C-bar_i X-hat))

on an augmented model with attack states (n = 12 + 5(d+1)) or without (n = 12); U0 = [m g, 0,
0, 0] is the hover feed-forward. Files: ``<name>.npz`` (arrays only, no pickle), ``<name>.json``
(the sealed manifest: setup hash, the npz's sha256, versions, status, rho, timings) and, when
certified, ``<name>_certificate.npz`` (P, rho and what they prove). :func:`load_design` refuses a
design stored for another setup, changed since it was written, stored under another name, or
"certified" without the certificate of exactly these gains.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from qsec.model.params import Setup

__all__ = ["ObserverBasedDesign", "save_design", "load_design", "load_certificate",
           "save_certificate", "bind_certificate", "checked_manifest", "read_manifest",
           "seal_manifest", "write_manifest", "STATUS_VALUES", "SEAL_KEY",
           "CERTIFICATE_BINDING"]

STATUS_VALUES = ("certified", "uncertified", "failed")


def _stack(arr, name, rows, cols):
    a = np.asarray(arr, dtype=float)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1:] != (rows, cols):
        raise ValueError(f"ObserverBasedDesign.{name}: must have shape (M, {rows}, {cols}) or "
                         f"({rows}, {cols}), got {np.shape(arr)}")
    if a.shape[0] < 1:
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
        Short identifier ('ours_security', 'conventional', ...).
    K1, K2 : array_like, shape (M, 4, n) or (4, n)
        Controller gains (per rule j, or common when M = 1).
    L : array_like, shape (M, n, 6) or (n, 6)
        Observer gains (per rule i, or common).
    attack_states : bool
        Whether X-bar contains the smoothed attack states (n = 12 + 5(d+1)) or not (n = 12).
    lag : int
        Lag order d of the attack models.
    status : {'certified', 'uncertified'}
        'certified' only with a proven certificate ('failed' is refused: a failure has no gains).
    label : str
        Human-readable provenance.
    info : dict
        JSON-able metadata (rho, margins, weights, timings ...).
    model_setup : Setup, optional
        The setup the gains were designed on: the observer's augmented models (25), fuzzy
        bases (24) and the feed-forward U0 of (34) are built from it when the design flies
        (:func:`qsec.simulate`), whatever plant is flown (:func:`load_design` sets it from
        the manifest's setup hash). None: built from the flown setup.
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
"""Manifest entry with the sha256 of every other entry (canonical JSON): names an edited field."""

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


def _read_npz(npz: Path, keys=None) -> dict:
    """The arrays of a sealed npz (no pickle); a truncated or foreign file is one clear error."""
    try:
        with np.load(npz, allow_pickle=False) as data:
            return {k: data[k] for k in (data.files if keys is None else keys)}
    except (zipfile.BadZipFile, OSError, EOFError, KeyError, ValueError) as exc:
        raise ValueError(f"{npz}: not a readable gains file "
                         f"({type(exc).__name__}: {exc})") from None


def read_manifest(path, required=()) -> dict:
    """A stored JSON manifest, after checking its seal and its required entries.

    Parameters
    ----------
    path : str or Path
    required : sequence of str

    Returns
    -------
    dict
        The manifest without its seal.

    Raises
    ------
    ValueError
        Naming the file and the entry: a missing file, invalid JSON, a missing seal or entry,
        an entry added, removed or edited since the manifest was written.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not a manifest")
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
    """The manifest of a stored data file, after checking the file's sha256 against it.

    Parameters
    ----------
    data_file, manifest_file : str or Path
    hash_key : str
        Manifest entry holding the sha256 of ``data_file`` (e.g. ``'npz_sha256'``).
    required : sequence of str
        Further entries the manifest must have.

    Returns
    -------
    dict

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


CERTIFICATE_BINDING = ("gains_sha256", "name", "setup_hash")
"""Entries of a certificate file beside P and rho naming what it proves: the gains file's sha256,
the design's name and the hash of the setup its loop is built on."""


def _certificate_path(stem: Path) -> Path:
    return stem.with_name(f"{stem.name}_certificate.npz")


def save_certificate(path, P, rho, name: str, setup_hash: str) -> dict:
    """Write the certificate (P, rho) of the stored gains ``path.npz``, bound to them.

    ``<path>_certificate.npz`` holds P, rho and :data:`CERTIFICATE_BINDING` (the sha256 of
    ``path.npz``, which must exist, ``name``, ``setup_hash``); :func:`load_design` certifies
    only gains, name and setup that match, so a resealed edit of the gains or a copy under
    another name is never certified.

    Parameters
    ----------
    path : str or Path
        The design without suffix, e.g. ``data/gains/ours_security``.
    P : ndarray
    rho : float or 0-d ndarray
        Stored as given (0-d float array): rewriting a loaded certificate keeps its bytes.
    name, setup_hash : str
        The design's name (the file's stem) and the manifest's setup hash.

    Returns
    -------
    dict
        The manifest entries ``certificate_file``, ``certificate_sha256`` and ``rho``.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> d = Path(tempfile.mkdtemp())
    >>> np.savez(d / "x.npz", K1=np.zeros(1))
    >>> fields = save_certificate(d / "x", np.eye(2), 2.0, "x", "0" * 64)
    >>> fields["certificate_file"]
    'x_certificate.npz'
    >>> with np.load(d / fields["certificate_file"]) as c:
    ...     print(sorted(c.files), str(c["name"]))
    ['P', 'gains_sha256', 'name', 'rho', 'setup_hash'] x
    """
    path = Path(path)
    npz = path.with_suffix(".npz")
    if not npz.is_file():
        raise ValueError(f"{npz}: no such gains file; a certificate is bound to stored gains")
    cert = _certificate_path(path)
    np.savez(cert, P=np.asarray(P, dtype=float), rho=np.asarray(rho, dtype=float),
             gains_sha256=np.array(_sha256(npz)), name=np.array(str(name)),
             setup_hash=np.array(str(setup_hash)))
    return {"certificate_file": cert.name, "certificate_sha256": _sha256(cert),
            "rho": float(rho)}


def _read_certificate(path: Path, manifest: dict) -> dict:
    """The certificate named by ``manifest``, checked against its sha256 and rho (not bound)."""
    js = path.with_suffix(".json")
    if manifest.get("certificate_file") is None:
        raise ValueError(f"{js}: certificate_file: missing; the design has no certificate")
    cert = path.parent / str(manifest["certificate_file"])
    if not cert.is_file():
        raise ValueError(f"{cert}: no such certificate (named by {js.name})")
    digest = _sha256(cert)
    if digest != manifest.get("certificate_sha256"):
        raise ValueError(f"{cert}: sha256 {digest[:12]}... does not match the manifest's "
                         f"{str(manifest.get('certificate_sha256'))[:12]}...; the file was changed")
    stored = _read_npz(cert)
    for key in ("P", "rho"):
        if key not in stored:
            raise ValueError(f"{cert}: {key}: missing")
    if float(stored["rho"]) != manifest.get("rho"):
        raise ValueError(f"{cert}: rho {float(stored['rho'])!r} differs from the manifest's "
                         f"{manifest.get('rho')!r}")
    return stored


def _checked_certificate(path: Path, manifest: dict) -> tuple[np.ndarray, np.ndarray]:
    """(P, rho as stored) of :func:`_read_certificate`, bound to these gains, name and setup."""
    stored = _read_certificate(path, manifest)
    cert = path.parent / str(manifest["certificate_file"])
    missing = [k for k in CERTIFICATE_BINDING if k not in stored]
    if missing:
        raise ValueError(f"{cert}: {missing[0]}: missing; the certificate does not name the "
                         "gains it proves (bind it: qsec.gains.bind_certificate)")
    bound = {"gains_sha256": _sha256(path.with_suffix(".npz")), "name": manifest["name"],
             "setup_hash": manifest["setup_hash"]}
    for key, value in bound.items():
        if str(stored[key]) != value:
            raise ValueError(f"{cert}: {key}: proves {str(stored[key])[:12]!r}..., the design "
                             f"is {str(value)[:12]!r}...; a certificate holds only for the "
                             "gains, name and setup it was made for")
    return stored["P"], stored["rho"]


def bind_certificate(path) -> Path:
    """Rewrite a stored design's unbound certificate bound to its gains (:func:`save_certificate`).

    For certificates that do not name their gains: manifest, gains and certificate are checked,
    the same P and rho (bit for bit) are written again with :data:`CERTIFICATE_BINDING` and
    the manifest is resealed. This trusts the manifest's pairing of certificate and gains: run
    it only on designs whose certificate was proven for their gains. A bound certificate is
    only checked (refused if it names other gains), never rebound.

    Parameters
    ----------
    path : str or Path
        The design without suffix, e.g. ``data/gains/ours_security``.

    Returns
    -------
    Path
        The manifest.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> d = Path(tempfile.mkdtemp())
    >>> np.savez(d / "x.npz", K1=np.zeros(1))
    >>> np.savez(d / "x_certificate.npz", P=np.eye(2), rho=np.array(2.0))     # unbound
    >>> _ = write_manifest({"name": "x", "status": "certified", "attack_states": False,
    ...                     "lag": 0, "setup_hash": "0" * 64, "rho": 2.0,
    ...                     "npz_sha256": _sha256(d / "x.npz"),
    ...                     "certificate_file": "x_certificate.npz",
    ...                     "certificate_sha256": _sha256(d / "x_certificate.npz")}, d / "x.json")
    >>> _ = bind_certificate(d / "x")
    >>> P, rho = load_certificate(d / "x")
    >>> print(rho)
    2.0
    """
    path = Path(path)
    js, manifest = _design_manifest(path)
    stored = _read_certificate(path, manifest)
    if any(k in stored for k in CERTIFICATE_BINDING):
        # bound already: never rebound (that would certify edited gains); a certificate bound
        # to these gains is left as it is
        _checked_certificate(path, manifest)
        return js
    if manifest["certificate_file"] != _certificate_path(path).name:
        raise ValueError(f"{js}: certificate_file: a certificate is stored as "
                         f"{_certificate_path(path).name}")
    manifest.update(save_certificate(path, stored["P"], stored["rho"], manifest["name"],
                                     manifest["setup_hash"]))
    return write_manifest(manifest, js)


def _design_manifest(path: Path) -> tuple[Path, dict]:
    """(``path.json``, its manifest) checked against ``path.npz`` and the file's stem."""
    js = path.with_suffix(".json")
    manifest = checked_manifest(path.with_suffix(".npz"), js, "npz_sha256", required=DESIGN_KEYS)
    if manifest["name"] != js.stem:
        raise ValueError(f"{js}: name {manifest['name']!r} differs from the file's stem "
                         f"{js.stem!r}; a design is stored and loaded under its own name")
    return js, manifest


def save_design(design: ObserverBasedDesign, path, setup, manifest_extra: dict | None = None,
                certificate=None) -> Path:
    """Write ``path.npz``, ``path.json`` (manifest) and the certificate.

    Parameters
    ----------
    design : ObserverBasedDesign
    path : str or Path
        Without suffix, e.g. ``data/gains/ours_security``; its stem must be ``design.name``.
    setup : Setup
        The setup the design belongs to: its hash goes into the manifest.
    manifest_extra : dict, optional
        Solver, timings, rho ... (JSON-able).
    certificate : (P, rho), optional
        Required with status 'certified', refused otherwise (:func:`save_certificate`).
        Without one, a certificate of earlier gains at that path is removed.

    Returns
    -------
    Path
        The manifest.

    Raises
    ------
    ValueError
        If ``design.model_setup`` is set and is not ``setup`` (by hash), the stem of ``path``
        is not ``design.name``, or ``certificate`` does not go with the status.

    Examples
    --------
    >>> import tempfile
    >>> from qsec.design.standin import standin_conventional_design
    >>> from qsec.model.params import paper_setup
    >>> setup, d = paper_setup(), Path(tempfile.mkdtemp())
    >>> design = standin_conventional_design(setup)
    >>> _ = save_design(design, d / design.name, setup)
    >>> load_design(d / design.name, setup).status
    'uncertified'
    >>> try:
    ...     save_design(design, d / "other", setup)
    ... except ValueError as exc:
    ...     print(str(exc)[:31])
    path: stem 'other' differs from
    """
    if design.model_setup is not None and design.model_setup.hash() != setup.hash():
        raise ValueError(f"ObserverBasedDesign.model_setup: the design was made on setup "
                         f"{design.model_setup.hash()[:12]}..., it cannot be stored for setup "
                         f"{setup.hash()[:12]}... (the manifest's setup hash names its model)")
    path = Path(path)
    if path.name != design.name:
        raise ValueError(f"path: stem {path.name!r} differs from ObserverBasedDesign.name "
                         f"{design.name!r}; a design is stored under its own name")
    if (certificate is None) == (design.status == "certified"):
        raise ValueError("certificate: a design with status 'certified' is stored with its "
                         "certificate (P, rho), any other without one; got status "
                         f"{design.status!r} and {'none' if certificate is None else 'one'}")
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
    if certificate is not None:
        P, rho = certificate
        manifest.update(save_certificate(path, P, rho, design.name, setup.hash()))
    elif _certificate_path(path).exists():
        _certificate_path(path).unlink()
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
        Refuse a design stored for another setup (default); with False it loads without a
        model setup.

    Returns
    -------
    ObserverBasedDesign
        With ``model_setup = setup`` when the manifest's ``setup_hash`` is ``setup.hash()``
        (so ``qsec.simulate(other_plant, design)`` flies with the design's own models),
        None otherwise.

    Raises
    ------
    ValueError
        If the manifest is missing, the npz hash does not match, the manifest's name is not
        the file's stem, the setup hash differs (with ``check_setup``), or a 'certified'
        design's certificate is missing, changed or not bound to these gains, name and setup.

    Examples
    --------
    >>> from qsec.model.params import paper_setup
    >>> d = load_design("data/gains/conventional", paper_setup())
    >>> d.name, d.status
    ('conventional', 'certified')
    """
    path = Path(path)
    js, manifest = _design_manifest(path)
    same_setup = manifest["setup_hash"] == setup.hash()
    if check_setup and not same_setup:
        raise ValueError(f"{js}: stored for setup {str(manifest['setup_hash'])[:12]}..., "
                         f"current setup is {setup.hash()[:12]}...; recompute the design "
                         "(qsec design) or load with the setup it was made for")
    arrays = _read_npz(path.with_suffix(".npz"), ("K1", "K2", "L"))
    if manifest["status"] == "certified":
        # refused, not loaded as uncertified: callers relying on it would fly unproven gains
        _checked_certificate(path, manifest)
    return ObserverBasedDesign(name=manifest["name"], attack_states=manifest["attack_states"],
                               lag=manifest["lag"], status=manifest["status"],
                               label=manifest.get("label", ""), info=manifest.get("info", {}),
                               model_setup=setup if same_setup else None, **arrays)


def load_certificate(path) -> tuple[np.ndarray, float]:
    """The stored certificate (P, rho) of a design, checked against the design's manifest.

    Parameters
    ----------
    path : str or Path
        The design without suffix; the certificate is the manifest's ``certificate_file``.

    Returns
    -------
    P : ndarray
    rho : float

    Raises
    ------
    ValueError
        If the design has no certificate, the certificate's sha256 or rho differs from the
        manifest's, it is not bound to the design (:data:`CERTIFICATE_BINDING`), or the gains
        file differs from the manifest's hash.

    Examples
    --------
    >>> P, rho = load_certificate("data/gains/conventional")
    >>> P.shape, round(rho, 3)
    ((56, 56), 1.605)
    """
    path = Path(path)
    P, rho = _checked_certificate(path, _design_manifest(path)[1])
    return P, float(rho)
