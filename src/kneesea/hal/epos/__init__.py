"""The maxon EPOS device profile shared by the driver and the simulated node.

What both ends of the CANopen link must agree on, and nothing that does I/O: object-dictionary
indexes (:mod:`.od`), the device state machine (:mod:`.state_machine`), the EMCY table
(:mod:`.emcy`) and the EDS of the EPOS 24/5 shipped with the package (:func:`eds_path`).
It lives under :mod:`kneesea.hal` because :mod:`kneesea.hardware` and :mod:`kneesea.sim` may
not import each other; it imports only :mod:`kneesea.hal`.
"""

from __future__ import annotations

import pickle
import threading
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import TypeVar

__all__ = ["EDS_FILENAME", "eds_path", "parsed_once"]

T = TypeVar("T")

EDS_FILENAME = "epos_24_5.eds"


def eds_path() -> Path:
    """Path of the shipped EPOS 24/5 EDS (derived from maxon's EPOS 70/10 EDS, see docs)."""
    return Path(str(resources.files(__package__) / "data" / EDS_FILENAME))


_PARSED: dict[tuple[str, int, int, int], bytes] = {}
_PARSED_LOCK = threading.Lock()


def parsed_once(path: Path, node_id: int, parse: Callable[..., T]) -> T:
    """``parse(str(path), node_id=node_id)`` — an object dictionary — parsed once per process.

    Each call returns a copy of its own: the first parse pickled and unpickled, since the
    object dictionaries of python-canopen are mutable objects its nodes hold. Parsing the EDS
    (``canopen.import_od``, configparser) takes ~25 ms, unpickling the copy ~1 ms; both the
    driver's connect and the simulated node's start need one. The file is known by its path,
    size and modification time (an edited file is parsed again). A result that cannot be
    pickled is parsed every time.
    """
    stat = path.stat()
    key = (str(path), int(node_id), stat.st_size, stat.st_mtime_ns)
    with _PARSED_LOCK:
        data = _PARSED.get(key)
    if data is not None:
        copy: T = pickle.loads(data)
        return copy
    parsed = parse(str(path), node_id=node_id)
    try:
        data = pickle.dumps(parsed, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, TypeError, AttributeError):
        return parsed
    with _PARSED_LOCK:
        _PARSED[key] = data
    return parsed
