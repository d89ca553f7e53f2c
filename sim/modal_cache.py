"""The modal table on disk: built once per machine and code version, read by every later process.

Building the table (:mod:`sim.modal_table`) solves the boom's finite-element model at 864 grid
points: about a second at start-up in every process that makes a twin (a console, each
experiment, a spawned worker). The table depends only on the machine's plant, geometry,
hardware and limits and on the code that computes it, so it is stored as ``modal-<digest>.npz``
under the cache directory, the digest a SHA-256 of the machine's parts (their repr: frozen
dataclasses of numbers and strings), of the source files that compute it and of the numpy and
scipy versions (their LAPACK solves it). A file that cannot be read, or holds other shapes, is
built again; a directory that cannot be written only costs the build.

Directory: ``AWP_CACHE_DIR``, else ``$XDG_CACHE_HOME/awp-console``, else
``~/.cache/awp-console``; ``AWP_CACHE_DIR=off`` turns the cache off.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import tempfile
from pathlib import Path

import numpy as np

ENV = "AWP_CACHE_DIR"
OFF = "off"
NAMES = ("l3", "theta2", "payload", "lift", "slew")

log = logging.getLogger(__name__)


def cache_dir() -> Path | None:
    """Where the tables go (None: the cache is off)."""
    d = os.environ.get(ENV, "").strip()
    if d == OFF:
        return None
    if d:
        return Path(d)
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg) if xdg else Path.home() / ".cache") / "awp-console"


@functools.lru_cache(maxsize=1)
def _code_digest() -> bytes:
    """The source of every module the table's numbers come from, and the solvers' versions."""
    import scipy

    from awp_console.sim import boom, hydraulics, lift_geometry, modal_table

    h = hashlib.sha256()
    for mod in (boom, hydraulics, lift_geometry, modal_table):
        h.update(Path(mod.__file__ or "").read_bytes())
    h.update(f"numpy {np.__version__} scipy {scipy.__version__}".encode())
    return h.digest()


def path_for(key: object) -> Path | None:
    """The file of the table for ``key`` (the machine's parts), or None with the cache off."""
    d = cache_dir()
    if d is None:
        return None
    h = hashlib.sha256(_code_digest())
    h.update(repr(key).encode())
    return d / f"modal-{h.hexdigest()[:32]}.npz"


def load(path: Path, shapes: tuple[tuple[int, ...], ...]) -> tuple[np.ndarray, ...] | None:
    """The arrays of :data:`NAMES` stored at ``path`` if they are there with these ``shapes``."""
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = tuple(np.array(f[n], dtype=float) for n in NAMES)
    except FileNotFoundError:
        return None
    except Exception as e:  # noqa: BLE001 - a torn or foreign file: build the table again
        log.info("modal table cache %s unreadable (%s): building it again", path, e)
        return None
    if tuple(a.shape for a in arrays) != shapes:
        log.info("modal table cache %s holds other shapes: building it again", path)
        return None
    return arrays


def store(path: Path, arrays: tuple[np.ndarray, ...]) -> None:
    """Write the arrays of :data:`NAMES` to ``path`` atomically (a reader sees all or nothing);
    a failure to write is logged, never raised."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".modal-", suffix=".npz")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **dict(zip(NAMES, arrays)))
        os.replace(tmp, path)
        tmp = None
    except OSError as e:
        log.info("modal table cache: cannot write %s (%s)", path, e)
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
