"""What the two torch networks (:mod:`safeinit.models.mlp`, :mod:`safeinit.models.set_network`)
share: deterministic torch execution, the seeded initialisation of their linear layers, and
their safe ``.pt`` files.

**Files.** A file is ``torch.save`` of a dict of plain values and tensors: ``format`` (a
:class:`TorchFileFormat`'s name), ``config``, the network's tensors, ``history`` and, last,
``checksum_sha256``: :meth:`TorchFileFormat.checksum`, a SHA-256 over ``format``, ``config`` and
``history`` (canonical JSON) and every tensor (name, dtype, shape, bytes;
:func:`safeinit.core.io.sha256_arrays`). Files are written through a buffer (torch names the
archive after the file it writes to, a buffer gets the fixed name ``archive``), so equal models
give equal bytes, and atomically (:func:`safeinit.core.io.atomic_path`). They are read with
``torch.load(weights_only=True)`` (no code from the file runs) and verified; every failure is a
``ModelFileError`` naming the file.

A module of its own, imported only by the torch modules: it imports torch.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import torch

from safeinit.core.io import atomic_path, sha256_arrays, sha256_bytes
from safeinit.core.portable import check_portable_kernels
from safeinit.models.base import ModelFileError

CHECKSUM_KEY = "checksum_sha256"
#: the plain values of a file that its checksum covers (besides the tensors)
CHECKED_VALUES = ("format", "config", "history")


# --------------------------------------------------------------------------------------------
# execution and initialisation
# --------------------------------------------------------------------------------------------
@contextlib.contextmanager
def torch_determinism(threads: int):
    """Run torch with ``threads`` intra-op threads and deterministic algorithms, restoring the
    previous settings afterwards (both are process-wide in torch). Raises
    ``safeinit.core.portable.PortableKernelsError`` first if a library runs other CPU kernels than
    the pinned ones."""
    check_portable_kernels(torch)
    previous_threads = torch.get_num_threads()
    previous_deterministic = torch.are_deterministic_algorithms_enabled()
    previous_warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.set_num_threads(int(threads))
    _set_deterministic_algorithms(True, warn_only=False)
    try:
        yield
    finally:
        torch.set_num_threads(previous_threads)
        _set_deterministic_algorithms(previous_deterministic, warn_only=previous_warn_only)


def _set_deterministic_algorithms(mode: bool, warn_only: bool) -> None:
    """What ``torch.use_deterministic_algorithms`` does for eager execution. The public function
    also sets the flag of torch's compiler (``torch._inductor.config``), which safeinit never
    uses, and importing that module costs 1.6 s in every process that trains or scores
    (measured with torch 2.13.0)."""
    torch._C._set_deterministic_algorithms(bool(mode), warn_only=bool(warn_only))


def init_linear_layers(layers, generator: torch.Generator) -> None:
    """Initialise ``layers`` (in order) as torch's ``nn.Linear`` default does, from
    ``generator``: weights Kaiming-uniform with ``a = sqrt(5)``, biases uniform in
    ``+-1/sqrt(in_features)``."""
    for layer in layers:
        torch.nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
        bound = 1.0 / math.sqrt(layer.in_features)
        torch.nn.init.uniform_(layer.bias, -bound, bound, generator=generator)


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TorchFileFormat:
    """One kind of ``.pt`` file: ``name`` (the ``format`` value, e.g. ``safeinit-mlp/2``),
    ``what`` (the kind of file in messages: "a safeinit <what> file"), ``tensors`` (the tensors a
    payload holds, by the names the checksum gives them) and ``older`` (formats of older
    safeinit versions, each with what to say about such a file)."""

    name: str
    what: str
    tensors: Callable[[Mapping[str, Any]], Mapping[str, Any]]
    older: Mapping[str, str] = field(default_factory=dict)

    def checksum(self, payload: Mapping[str, Any]) -> str:
        """SHA-256 over a payload's content: :data:`CHECKED_VALUES` (canonical JSON) and every
        tensor (name, dtype, shape, bytes). Any flipped bit of a weight or value changes it;
        ``TypeError`` if a tensor is not one, ``KeyError`` if a part is missing."""
        tensors = self.tensors(payload)
        if not all(isinstance(t, torch.Tensor) for t in tensors.values()):
            raise TypeError("the model's weights are not all tensors")
        arrays = {name: t.detach().cpu().numpy() for name, t in tensors.items()}
        values = json.dumps({key: payload[key] for key in CHECKED_VALUES}, sort_keys=True)
        return sha256_bytes(values.encode() + sha256_arrays(arrays).encode())

    def to_bytes(self, payload: Mapping[str, Any]) -> bytes:
        """The file's bytes: ``payload`` (its ``format`` this one's) with its checksum last."""
        if payload.get("format") != self.name:
            raise ValueError(f"a {self.name} file needs format {self.name!r}, got "
                             f"{payload.get('format')!r}")
        content = dict(payload)
        content[CHECKSUM_KEY] = self.checksum(content)
        buffer = io.BytesIO()
        torch.save(content, buffer)
        return buffer.getvalue()

    def write(self, payload: Mapping[str, Any], path) -> Path:
        """Write ``payload`` (:meth:`to_bytes`) to ``path`` atomically; returns the path."""
        path = Path(path)
        data = self.to_bytes(payload)
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(data)
        return path

    def read(self, path) -> dict:
        """The verified payload of a file of this format; ``ModelFileError`` naming the file when
        it is missing, not a safe torch file, of another format, or does not match its
        checksum. What the payload holds is for the caller to check (in :func:`content_checks`)."""
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(path, "no such file")
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as error:  # noqa: BLE001 - any failure to read is a bad file
            raise ModelFileError(path, f"is damaged or not a safeinit {self.what} file (it cannot "
                                       f"be read as a safe torch file: "
                                       f"{_without_pickle_advice(error)})") from None
        found = payload.get("format") if isinstance(payload, dict) else None
        if isinstance(found, str) and found in self.older:
            raise ModelFileError(path, self.older[found])
        if found != self.name:
            raise ModelFileError(path, f"is damaged or not a safeinit {self.what} file (not a "
                                       f"{self.name} {self.what} file)")
        with content_checks(path):
            ok = payload.get(CHECKSUM_KEY) == self.checksum(payload)
        if not ok:
            raise ModelFileError(path, "content does not match its checksum (damaged or edited)")
        return payload

    def holds(self, path) -> bool:
        """Whether ``path`` reads as a safe torch file of this format (unverified); False for
        any other or unreadable file."""
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # noqa: BLE001 - not ours to judge here: read() names the problem
            return False
        return isinstance(payload, dict) and payload.get("format") == self.name


@contextlib.contextmanager
def content_checks(path):
    """Turn a ``KeyError``, ``TypeError``, ``ValueError``, ``AttributeError`` or
    ``RuntimeError`` raised in the block (reading a file's content) into a ``ModelFileError``
    naming ``path`` ("inconsistent content ...")."""
    try:
        yield
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, RuntimeError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from None


def check_tensors(tensors: Mapping[str, Any], expected: Mapping[str, tuple]) -> None:
    """``ValueError`` unless ``tensors`` are exactly the names of ``expected``, each a tensor of
    its shape with finite values."""
    if set(tensors) != set(expected):
        raise ValueError(f"tensor names {sorted(tensors)} differ from {sorted(expected)}")
    for name, tensor in tensors.items():
        if not isinstance(tensor, torch.Tensor) or tuple(tensor.shape) != tuple(expected[name]):
            shape = tuple(tensor.shape) if isinstance(tensor, torch.Tensor) else type(tensor)
            raise ValueError(f"{name} has shape {shape}, expected {tuple(expected[name])}")
        if not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"{name} holds NaN or infinite values")


def _without_pickle_advice(error: Exception) -> str:
    """torch's error text minus its advice to load with ``weights_only=False`` (which would run
    arbitrary code from the file): what the user needs is that the file is not a safe model."""
    first = str(error).strip().splitlines()[0] if str(error).strip() else ""
    if "weights_only" in str(error) or "pickle" in str(error).lower():
        return type(error).__name__
    return f"{type(error).__name__}: {first[:200]}"
