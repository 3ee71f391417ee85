"""File helpers shared by every stage: atomic writes, checksums, clear errors naming the file."""

import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


REMEDY = ("run `python -m safeinit.pipeline.verify OUTPUT_DIR --repair` (it deletes the damaged file "
          "and every file built from it), then run the pipeline again: it rebuilds them")
JSON_CHECKSUM_KEY = "_sha256"
NPZ_CHECKSUM_KEY = "_sha256"


class DataFileError(RuntimeError):
    """A pipeline file is missing, truncated, corrupted or does not match what was expected.

    The message names the file and what is wrong; for a file that exists it ends with the remedy
    (:data:`REMEDY`): a damaged output is deleted with what was built from it, and rebuilt.
    Snakemake does not rebuild a damaged file whose time stamp is unchanged ("Nothing to be
    done"), nor a missing one whose downstream files exist, so both deletions are needed.
    ``reason``: the message without the remedy.
    """

    def __init__(self, message, remedy=REMEDY):
        message = self.reason = str(message)
        if remedy and "not found" not in message and remedy not in message:
            message = f"{message}; {remedy}"
        super().__init__(message)


@contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    A job killed mid-write leaves at most a ``.tmp`` file, never a half-written output that a
    later run could take for complete.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = suffix if suffix is not None else "".join(path.suffixes) or ".tmp"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes files private; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_text_atomic(path, text):
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)


def _json_checksum(obj):
    """SHA-256 of the canonical (sorted, compact) JSON text of a JSON-loaded object."""
    return sha256_bytes(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode())


def write_json_atomic(path, obj):
    """Write the mapping ``obj`` as sorted, indented JSON atomically, with a checksum.

    The file holds one extra key, ``"_sha256"``: the SHA-256 of the canonical JSON of the other
    keys, which :func:`read_json` verifies and removes. Byte-stable for equal content.
    """
    if not isinstance(obj, dict):
        raise TypeError(f"write_json_atomic writes a mapping, got {type(obj).__name__}")
    # through text and back: numpy scalars, tuples and integer keys become what a reader sees
    plain = json.loads(json.dumps(obj, default=_json_default))
    plain.pop(JSON_CHECKSUM_KEY, None)
    plain[JSON_CHECKSUM_KEY] = _json_checksum(plain)
    write_text_atomic(path, json.dumps(plain, indent=2, sort_keys=True) + "\n")


def read_json(path, checked=True):
    """Read a JSON mapping written by :func:`write_json_atomic`, verifying its checksum.

    Raises :class:`DataFileError` naming the file when it is missing, not JSON, lacks its
    checksum or does not match it (a damaged or hand-edited file). ``checked=False`` reads any
    JSON file (one not written by this package) without the checksum test.
    """
    path = Path(path)
    if not path.exists():
        raise DataFileError(f"{path}: file not found")
    try:
        obj = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DataFileError(f"{path}: not valid JSON ({exc})") from exc
    if not checked:
        return obj
    if not isinstance(obj, dict) or JSON_CHECKSUM_KEY not in obj:
        raise DataFileError(f"{path}: has no checksum (written by an older version or by hand)")
    recorded = obj.pop(JSON_CHECKSUM_KEY)
    if recorded != _json_checksum(obj):
        raise DataFileError(f"{path}: content does not match its checksum (damaged or edited)")
    return obj


def write_npz_atomic(path, arrays):
    """Write the named arrays ``arrays`` to ``path`` (``.npz``) atomically, with a checksum.

    The archive holds one extra array, ``"_sha256"`` (:func:`sha256_arrays` of the others),
    which :func:`read_npz` verifies. No object arrays (files are read with ``allow_pickle=False``).
    """
    import numpy as np

    arrays = {name: np.asarray(value) for name, value in arrays.items()}
    if NPZ_CHECKSUM_KEY in arrays:
        raise ValueError(f"array name {NPZ_CHECKSUM_KEY!r} is reserved for the checksum")
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, **arrays, **{NPZ_CHECKSUM_KEY: np.array(sha256_arrays(arrays))})


def read_npz(path):
    """The arrays of a ``.npz`` file written by :func:`write_npz_atomic`, checksum verified.

    Raises :class:`DataFileError` naming the file when it is missing, unreadable, lacks its
    checksum or does not match it.
    """
    import numpy as np

    path = Path(path)
    if not path.exists():
        raise DataFileError(f"{path}: file not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except Exception as exc:  # zip or npy damage: the same thing to the user
        raise DataFileError(f"{path}: not a readable .npz file ({type(exc).__name__}: {exc})") \
            from exc
    if NPZ_CHECKSUM_KEY not in arrays:
        raise DataFileError(f"{path}: has no checksum (written by an older version or by hand)")
    recorded = str(arrays.pop(NPZ_CHECKSUM_KEY))
    if recorded != sha256_arrays(arrays):
        raise DataFileError(f"{path}: content does not match its checksum (damaged or edited)")
    return arrays


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def sha256_bytes(data):
    """Hex SHA-256 of a bytes object."""
    return hashlib.sha256(data).hexdigest()


def sha256_arrays(arrays):
    """Hex SHA-256 over named numpy arrays (name, dtype, shape and bytes, in sorted name order)."""
    import numpy as np

    digest = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        digest.update(name.encode())
        digest.update(str(arr.dtype).encode())
        digest.update(repr(arr.shape).encode())
        digest.update(arr.tobytes())
    return digest.hexdigest()
