"""Readers of an appendage's clamped modal data: TOML, CSV, NASA 42 flex files, Nastran F06.

Each reader returns a :class:`ModalData`: natural frequencies (rad/s), damping ratios (None when
the file gives none), generalised (modal) masses and the participation factors ``L`` (6 x n,
rows Tx, Ty, Tz, Rx, Ry, Rz, about the interface in the appendage's axes; see
:mod:`flexsat.spacecraft.appendages`). The formats (docs/config.md, "Modal data files"):

* ``toml``: the inline keys of a modal appendage (``frequencies`` or ``frequencies_hz``,
  ``damping_ratios``, ``modal_masses``, ``participation``, ``kinds``);
* ``csv``: one row per mode, a header naming the columns ``frequency_hz`` or ``frequency``
  (rad/s), ``Tx, Ty, Tz, Rx, Ry, Rz`` and optionally ``damping_ratio``, ``modal_mass``,
  ``kind``; lines starting with ``#`` are comments;
* ``42``: NASA 42's flex file (``InOut/Flex_*.txt``: the non-zero modal mass, stiffness and
  damping matrix elements, and the linear and angular momentum modal integrals Pf and Hf, 3 x
  Nf, which are the translation and rotation participation factors);
* ``f06``: a Nastran F06 of a modal solution (SOL 103) with ``MEFFMASS`` output: the real
  eigenvalue table (radians, generalised mass) and the modal participation factors ``T1 .. R3``
  (Nastran's, divided by the generalised mass, so ``L = factor x generalised mass``), taken about
  the reference point, which must be the interface (``PARAM,GRDPNT``), in the basic frame, which
  must be the appendage's.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flexsat.config import read_toml, take_floats
from flexsat.errors import ConfigError
from flexsat.names import FLEXIBLE_KINDS, PARTICIPATION_ROWS

__all__ = ["FORMATS", "ModalData", "read_modal_data", "take_damping_ratios", "take_kinds"]

FORMATS = ("toml", "csv", "42", "f06")
"""The modal data file formats."""

_ROWS = PARTICIPATION_ROWS


@dataclass(frozen=True, eq=False)
class ModalData:
    """Clamped modes of an appendage.

    Attributes
    ----------
    frequencies : ndarray, shape (n,)
        Natural frequencies, rad/s, positive.
    damping_ratios : ndarray, shape (n,) or None
        Modal damping ratios (None: the file gives none).
    modal_masses : ndarray, shape (n,)
        Generalised masses (1 for mass-normalised modes).
    participation : ndarray, shape (6, n)
        Participation factors ``L`` (rows Tx, Ty, Tz, Rx, Ry, Rz).
    kinds : tuple of str
        ``"bending"`` or ``"torsion"`` per mode (default bending).
    """

    frequencies: np.ndarray
    damping_ratios: np.ndarray | None
    modal_masses: np.ndarray
    participation: np.ndarray
    kinds: tuple[str, ...]

    @property
    def n_modes(self) -> int:
        """Number of modes n."""
        return len(self.frequencies)

    def first(self, count: int) -> ModalData:
        """The first modes.

        Parameters
        ----------
        count : int
            How many, 1 to :attr:`n_modes`.

        Returns
        -------
        ModalData
        """
        return ModalData(
            frequencies=self.frequencies[:count],
            damping_ratios=None if self.damping_ratios is None else self.damping_ratios[:count],
            modal_masses=self.modal_masses[:count],
            participation=self.participation[:, :count],
            kinds=self.kinds[:count],
        )

    def with_damping(self, ratios: np.ndarray) -> ModalData:
        """A copy with other damping ratios.

        Parameters
        ----------
        ratios : ndarray, shape (n,)
            Modal damping ratios.

        Returns
        -------
        ModalData
        """
        return replace(self, damping_ratios=np.asarray(ratios, dtype=float))

    def with_kinds(self, kinds: tuple[str, ...]) -> ModalData:
        """A copy with other coordinate kinds.

        Parameters
        ----------
        kinds : tuple of str, length n
            ``"bending"`` or ``"torsion"`` per mode.

        Returns
        -------
        ModalData
        """
        return replace(self, kinds=tuple(kinds))

    @classmethod
    def from_table(cls, table: Mapping[str, Any], path: str, source: str | None) -> ModalData:
        """Read the modal keys of a TOML table (an appendage or a modal data file).

        Parameters
        ----------
        table : mapping
            With ``frequencies`` (rad/s) or ``frequencies_hz``, ``participation`` (6 rows of n),
            optionally ``damping_ratios``, ``modal_masses``, ``kinds``.
        path : str
            Dotted path of the table, for messages.
        source : str or None
            The file, for messages.

        Returns
        -------
        ModalData
        """
        given = [key for key in ("frequencies", "frequencies_hz") if key in table]
        if len(given) != 1:
            raise ConfigError(
                path, None, "give exactly one of frequencies (rad/s) and frequencies_hz", source
            )
        key = given[0]
        values = take_floats(table, key, path, positive=True, source=source)
        scale = 2 * math.pi if key == "frequencies_hz" else 1.0
        frequencies = scale * np.array(values)
        n = len(frequencies)
        if n == 0:
            raise ConfigError(f"{path}.{key}", [], "must list at least one mode", source)
        where = f"{path}.participation"
        rows = table.get("participation")
        if not isinstance(rows, list) or len(rows) != 6:
            raise ConfigError(
                where, rows, f"must be 6 rows ({', '.join(_ROWS)}) of {n} numbers", source
            )
        participation = np.array(
            [
                take_floats({_ROWS[i]: row}, _ROWS[i], where, length=n, source=source)
                for i, row in enumerate(rows)
            ]
        )
        masses = take_floats(
            table, "modal_masses", path, length=n, default=(1.0,) * n, positive=True, source=source
        )
        damping = None
        if "damping_ratios" in table:
            damping = take_damping_ratios(table, path, n, source)
        kinds = take_kinds(table, path, n, source) if "kinds" in table else ("bending",) * n
        return _checked(frequencies, damping, np.array(masses), participation, kinds, path, source)


def take_damping_ratios(
    table: Mapping[str, Any], path: str, n: int, source: str | None
) -> np.ndarray:
    """``table["damping_ratios"]``: one ratio for every mode, or one for each of ``n``.

    Parameters
    ----------
    table : mapping
        The table holding ``damping_ratios``.
    path : str
        Its dotted path, for messages.
    n : int
        The number of modes.
    source : str or None
        The file, for messages.

    Returns
    -------
    ndarray, shape (n,)
        Each 0 to 1.
    """
    value = table["damping_ratios"]
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value] * n
    ratios = take_floats(
        {"damping_ratios": value},
        "damping_ratios",
        path,
        length=n,
        nonnegative=True,
        maximum=1.0,
        source=source,
    )
    return np.array(ratios)


def take_kinds(table: Mapping[str, Any], path: str, n: int, source: str | None) -> tuple[str, ...]:
    """``table["kinds"]``: ``"bending"`` or ``"torsion"`` for each of ``n`` modes.

    Parameters
    ----------
    table : mapping
        The table holding ``kinds``.
    path : str
        Its dotted path, for messages.
    n : int
        The number of modes.
    source : str or None
        The file, for messages.

    Returns
    -------
    tuple of str

    Raises
    ------
    ConfigError
        Naming ``<path>.kinds`` or the entry.
    """
    kinds = table["kinds"]
    if not isinstance(kinds, list) or len(kinds) != n:
        raise ConfigError(
            f"{path}.kinds", kinds, f"must give the kind of each of {n} modes", source
        )
    for i, kind in enumerate(kinds):
        if kind not in FLEXIBLE_KINDS:
            raise ConfigError(f"{path}.kinds[{i}]", kind, "must be 'bending' or 'torsion'", source)
    return tuple(kinds)


def _checked(
    frequencies: np.ndarray,
    damping: np.ndarray | None,
    masses: np.ndarray,
    participation: np.ndarray,
    kinds: tuple[str, ...],
    where: str,
    source: str | None,
) -> ModalData:
    n = len(frequencies)
    if n == 0:
        raise ConfigError(where, None, "no modes found", source)
    problems = [
        (np.all(np.isfinite(frequencies)) and np.all(frequencies > 0), "frequencies positive"),
        (np.all(frequencies <= 1e5), "frequencies at most 1e5 rad/s"),
        (np.all(np.isfinite(masses)) and np.all(masses > 0), "modal masses positive"),
        (participation.shape == (6, n), f"participation factors 6 x {n}"),
        (np.all(np.isfinite(participation)), "participation factors finite"),
        (damping is None or np.all((damping >= 0) & (damping <= 1)), "damping ratios 0 to 1"),
        (len(kinds) == n and all(k in FLEXIBLE_KINDS for k in kinds), "kinds bending/torsion"),
    ]
    for good, what in problems:
        if not good:
            raise ConfigError(where, None, f"the modal data must have {what}", source)
    return ModalData(frequencies, damping, masses, participation, kinds)


def read_modal_data(path: Path, fmt: str, where: str, config: str | None = None) -> ModalData:
    """Read a modal data file.

    Parameters
    ----------
    path : Path
        The file.
    fmt : str
        One of :data:`FORMATS`.
    where : str
        The config key that names the file, for messages.
    config : str, optional
        The config file, for messages.

    Returns
    -------
    ModalData

    Raises
    ------
    ConfigError
        Naming the file and what is missing or malformed in it.
    """
    source = str(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else str(exc)
        message = f"the modal data file cannot be read: {reason}"
        raise ConfigError(where, source, message, config) from None
    if fmt == "toml":
        return ModalData.from_table(read_toml(path), "", source)
    readers = {"csv": _csv, "42": _flex42, "f06": _f06}
    return readers[fmt](text, source)


def _number(token: str, where: str, source: str) -> float:
    try:
        value = float(token.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise ConfigError(where, token, "must be a number", source) from None
    if not math.isfinite(value):
        raise ConfigError(where, token, "must be finite", source)
    return value


def _csv(text: str, source: str) -> ModalData:
    lines = [
        line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")
    ]
    reader = csv.DictReader(lines, skipinitialspace=True)
    header = [name.strip() for name in reader.fieldnames or ()]
    frequency = [name for name in ("frequency_hz", "frequency") if name in header]
    missing = [name for name in _ROWS if name not in header]
    if len(frequency) != 1 or missing:
        raise ConfigError(
            "(header)",
            header,
            "needs the columns frequency_hz or frequency (rad/s) and Tx, Ty, Tz, Rx, Ry, Rz "
            "(optional: damping_ratio, modal_mass, kind)",
            source,
        )
    rows = [{k.strip(): (v or "").strip() for k, v in row.items() if k} for row in reader]

    def column(name: str, default: float | None = None) -> np.ndarray | None:
        if name not in header:
            return None if default is None else np.full(len(rows), default)
        return np.array(
            [_number(row[name], f"row {i + 1}.{name}", source) for i, row in enumerate(rows)]
        )

    scale = 2 * math.pi if frequency == ["frequency_hz"] else 1.0
    kinds = tuple(row["kind"] for row in rows) if "kind" in header else ("bending",) * len(rows)
    return _checked(
        scale * column(frequency[0]),
        column("damping_ratio"),
        column("modal_mass", 1.0),
        np.array([column(name) for name in _ROWS]),
        kinds,
        "(rows)",
        source,
    )


def _flex42(text: str, source: str) -> ModalData:
    """NASA 42's flex file: sections headed by ``****`` lines, values before ``!`` comments."""
    sections: dict[str, list[list[str]]] = {}
    current = "(head)"
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("*"):
            current = stripped.strip("* ").lower()
            sections[current] = []
            continue
        values = stripped.split("!")[0].split()
        if values and not stripped.startswith("<"):
            sections.setdefault(current, []).append(values)
    head = sections.get("(head)", [])
    # The head holds the description (a line of its own) and then the number of modes.
    counts = [v for v in head if len(v) == 1 and v[0].isdigit()]
    if not counts:
        raise ConfigError("Number of Flex Modes", None, "not found", source)
    n = int(counts[-1][0])

    def section(word: str) -> list[list[str]]:
        for title, rows in sections.items():
            if word in title:
                return rows
        raise ConfigError(word, None, "section not found in the flex file", source)

    def diagonal(word: str) -> np.ndarray:
        rows = section(word)
        values = np.zeros(n)
        for row in rows[1:]:
            i, j = int(row[0]), int(row[1])
            if i != j:
                raise ConfigError(
                    word, row, "off-diagonal modal matrix elements are not supported", source
                )
            values[i] = _number(row[2], f"{word}[{i}]", source)
        return values

    def integral(word: str) -> np.ndarray:
        rows = section(word)
        if len(rows) < n or any(len(row) < 3 for row in rows[:n]):
            raise ConfigError(word, None, f"needs {n} lines of x y z", source)
        return np.array(
            [
                [_number(v, f"{word} mode {k}", source) for v in row[:3]]
                for k, row in enumerate(rows[:n])
            ]
        ).T

    mass = diagonal("mass matrix")
    stiffness = diagonal("stiffness matrix")
    damping = diagonal("damping matrix")
    if np.any(mass <= 0) or np.any(stiffness <= 0):
        raise ConfigError(
            "mass / stiffness matrix",
            None,
            "every mode needs a positive modal mass and stiffness",
            source,
        )
    frequencies = np.sqrt(stiffness / mass)
    participation = np.vstack([integral("linear momentum"), integral("angular momentum")])
    return _checked(
        frequencies,
        damping / (2 * np.sqrt(stiffness * mass)),
        mass,
        participation,
        ("bending",) * n,
        "(flex file)",
        source,
    )


_INT = re.compile(r"^\d+$")


def _f06_table(lines: list[str], title: str, width: int, source: str) -> dict[int, list[float]]:
    """Rows ``<mode> <width numbers>`` of every page of the table called ``title``.

    A title is a centred line of capitals without digits; rows count from the title until
    another title (page headers and column headings leave the table open).
    """
    key = title.replace(" ", "")
    rows: dict[int, list[float]] = {}
    inside = False
    for line in lines:
        squeezed = line.replace(" ", "")
        indent = len(line) - len(line.lstrip())
        if indent >= 20 and squeezed.isupper() and not any(c.isdigit() for c in line):
            inside = squeezed == key
            continue
        tokens = line.split()
        if inside and len(tokens) == width + 1 and _INT.match(tokens[0]):
            try:
                rows[int(tokens[0])] = [float(t) for t in tokens[1:]]
            except ValueError:
                continue
    if not rows:
        raise ConfigError(title, None, "table not found in the F06", source)
    return rows


def _f06(text: str, source: str) -> ModalData:
    lines = text.splitlines()
    eigen = _f06_table(lines, "R E A L   E I G E N V A L U E S", 6, source)
    factors = _f06_table(lines, "MODAL PARTICIPATION FACTORS", 7, source)
    modes = sorted(eigen)
    missing = [m for m in modes if m not in factors]
    if missing:
        raise ConfigError(
            "MODAL PARTICIPATION FACTORS", missing, "modes without participation factors", source
        )
    # Eigenvalue rows: extraction order, eigenvalue, radians, cycles, generalised mass, stiffness.
    frequencies = np.array([eigen[m][2] for m in modes])
    masses = np.array([eigen[m][4] for m in modes])
    # Participation rows: frequency, T1, T2, T3, R1, R2, R3 (Nastran's, per unit modal mass).
    participation = np.array([factors[m][1:] for m in modes]).T * masses
    return _checked(
        frequencies, None, masses, participation, ("bending",) * len(modes), "(F06)", source
    )
