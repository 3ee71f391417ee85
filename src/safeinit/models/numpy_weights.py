"""The safe ``.pt`` files of :mod:`safeinit.models.torch_common` read with numpy alone, and the
two networks as scorers that need no torch: what the online call loads (importing torch takes
seconds; scoring needs none of it).

A ``.pt`` file is a zip archive: ``<archive>/data.pkl`` (a pickle of plain values whose tensors
are ``torch._utils._rebuild_tensor_v2`` of storages) and one raw little-endian member
``<archive>/data/<key>`` per storage. :func:`read_weights_file` unpickles ``data.pkl`` with an
allow-list of exactly those names (``collections.OrderedDict``, the typed storages, the tensor
rebuild), each mapped to numpy: any other global, a big-endian archive or a reduce of anything
else is refused, so no code from the file runs (as ``torch.load(weights_only=True)``). The
payload's checksum (:meth:`safeinit.models.torch_common.TorchFileFormat.checksum`: canonical JSON
of ``format``, ``config``, ``history`` and every tensor's name, dtype, shape and bytes) is then
verified. The scorers give the bits of the torch modules' scoring paths: the set network's is
the same numba kernel (:mod:`safeinit.models.set_scoring`), the MLP's the same float32
standardisation, layers summed in :mod:`safeinit.models.fixed_order`'s order and ReLU, then
the logistic function in float32 (``tests/models/test_numpy_weights.py`` compares both with torch).
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path

import numpy as np

from safeinit.core.io import sha256_arrays, sha256_bytes
from safeinit.models.base import MLP_FILE_FORMAT, ModelFileError
from safeinit.models.set_scoring import (compiled_set_network_of_state, scene_scores,
                                         success_probability)

SET_NETWORK_FORMAT = "safeinit-setnet/1"
CHECKSUM_KEY = "checksum_sha256"
#: torch's typed storages (the ``storage_type`` of a persistent id) -> numpy dtype
_STORAGES = {"FloatStorage": np.float32, "DoubleStorage": np.float64, "LongStorage": np.int64,
             "IntStorage": np.int32, "BoolStorage": np.bool_, "HalfStorage": np.float16}


class _Storage:
    def __init__(self, dtype):
        self.dtype = dtype


def _rebuild_tensor(storage, offset, size, stride, requires_grad=False, hooks=None,
                    metadata=None):
    """A tensor of a storage as a numpy array (a copy, C-contiguous)."""
    itemsize = storage.dtype.itemsize
    view = np.lib.stride_tricks.as_strided(storage[offset:], shape=tuple(size),
                                           strides=tuple(s * itemsize for s in stride))
    return np.ascontiguousarray(view)


class _WeightsUnpickler(pickle.Unpickler):
    """The allow-listed unpickler of ``data.pkl`` (module docstring)."""

    def __init__(self, handle, archive: zipfile.ZipFile, prefix: str):
        super().__init__(handle)
        self.archive, self.prefix = archive, prefix

    def find_class(self, module, name):
        if (module, name) == ("collections", "OrderedDict"):
            return dict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor
        if module == "torch" and name in _STORAGES:
            return _Storage(np.dtype(_STORAGES[name]))
        raise pickle.UnpicklingError(f"refused global {module}.{name}")

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"
                and isinstance(pid[1], _Storage)):
            raise pickle.UnpicklingError(f"refused persistent id {pid!r:.80}")
        data = self.archive.read(f"{self.prefix}/data/{pid[2]}")
        return np.frombuffer(data, dtype=pid[1].dtype.newbyteorder("<"))


def read_weights_file(path, expected_format: str, tensors) -> dict:
    """The verified payload of a ``.pt`` file of ``expected_format``, tensors as numpy arrays;
    ``tensors(payload)`` names the arrays the checksum covers. ``ModelFileError`` naming the file
    when it is missing, not such a file, or does not match its checksum."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, "no such file")
    try:
        with zipfile.ZipFile(path) as archive:
            pickled = [n for n in archive.namelist() if n.endswith("/data.pkl")]
            if len(pickled) != 1:
                raise ValueError("no single data.pkl")
            prefix = pickled[0].removesuffix("/data.pkl")
            order = archive.read(f"{prefix}/byteorder").decode() \
                if f"{prefix}/byteorder" in archive.namelist() else "little"
            if order != "little":
                raise ValueError(f"byte order {order}")
            with archive.open(pickled[0]) as handle:
                payload = _WeightsUnpickler(handle, archive, prefix).load()
    except Exception as error:  # noqa: BLE001 - any failure to read is a bad file
        raise ModelFileError(path, f"is damaged or not a safeinit {expected_format} file (it "
                                   f"cannot be read as a safe weights file: "
                                   f"{type(error).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != expected_format:
        raise ModelFileError(path, f"is not a {expected_format} file")
    try:
        arrays = tensors(payload)
        values = json.dumps({key: payload[key] for key in ("format", "config", "history")},
                            sort_keys=True)
        ok = payload.get(CHECKSUM_KEY) == sha256_bytes(values.encode()
                                                       + sha256_arrays(arrays).encode())
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(path, f"inconsistent content ({type(error).__name__}: {error})") \
            from None
    if not ok:
        raise ModelFileError(path, "content does not match its checksum (damaged or edited)")
    return payload


def read_format(path) -> str | None:
    """The ``format`` of a safe ``.pt`` file (unverified), None for any other file."""
    try:
        with zipfile.ZipFile(path) as archive:
            pickled = [n for n in archive.namelist() if n.endswith("/data.pkl")]
            with archive.open(pickled[0]) as handle:
                payload = _WeightsUnpickler(handle, archive,
                                            pickled[0].removesuffix("/data.pkl")).load()
    except Exception:  # noqa: BLE001 - not ours to judge here
        return None
    found = payload.get("format") if isinstance(payload, dict) else None
    return found if isinstance(found, str) else None


class SetNetworkScorer:
    """A fitted set network (``set_net``) as its compiled record: what
    :class:`~safeinit.models.set_network.SetNetworkRanker` scores scenes with, no torch."""

    classes_ = np.array([0, 1])

    def __init__(self, compiled, n_vehicles: int | None):
        self.compiled = compiled
        self.n_vehicles_ = None if n_vehicles is None else int(n_vehicles)  # None: any N

    def scene_decision_function(self, states, goals, grid, params, threads: int = 1):
        """Scores ``[M]`` of scenes (the ranker's :meth:`scene_decision_function`)."""
        n = np.shape(states)[-2] if np.ndim(states) == 3 else None
        if n is None or (self.n_vehicles_ is not None and n != self.n_vehicles_):
            raise ValueError(f"scenes of N = {n} vehicles ([M, N, 3] expected), the model was "
                             f"fitted on N = {self.n_vehicles_}")
        return scene_scores(self.compiled, states, goals, grid, params, threads)

    def scene_probability(self, states, goals, grid, params, threads: int = 1):
        return success_probability(self, states, goals, grid, params, threads)


def read_set_network(path) -> SetNetworkScorer:
    """The :class:`SetNetworkScorer` of a file of ``save_set_network``."""
    payload = read_weights_file(path, SET_NETWORK_FORMAT, lambda p: dict(p["state_dict"]))
    try:
        config = payload["config"]
        compiled = compiled_set_network_of_state(payload["state_dict"],
                                                 int(config["edge_layers"]))
        n = config["n_vehicles"]
        return SetNetworkScorer(compiled, None if n is None else int(n))
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(Path(path), f"inconsistent content ({type(error).__name__}: "
                                         f"{error})") from None


class MLPScorer:
    """The paper's network (``TorchMLPClassifier``) as its float32 arrays: ``(x - mean) / std``,
    a fixed-order hidden layer, ReLU, the output layer, the logistic function; no torch."""

    classes_ = np.array([0, 1])

    def __init__(self, mean, std, hidden_w, hidden_b, output_w, output_b):
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        self.mean, self.std = f32(mean), f32(std)
        self.layers = ((f32(hidden_w), f32(hidden_b)), (f32(output_w), f32(output_b)))
        self.n_features_in_ = self.mean.shape[0]

    def _logits(self, X) -> np.ndarray:
        x = np.asarray(X, dtype=np.float64).astype(np.float32)
        if x.ndim != 2 or x.shape[1] != self.n_features_in_:
            raise ValueError(f"X must have shape [n, {self.n_features_in_}], got {x.shape}")
        h = (x - self.mean) / self.std
        for index, (w, b) in enumerate(self.layers):
            h = _fixed_order_linear(h, w, b)
            h = np.maximum(h, np.float32(0.0)) if index == 0 else h
        return h[:, 0]

    def decision_function(self, X) -> np.ndarray:
        """``[n]`` float64 of the float32 logits: the bits of ``TorchMLPClassifier``'s."""
        return self._logits(X).astype(np.float64)

    def predict_proba(self, X) -> np.ndarray:
        """``[n, 2]`` ``(1 - p, p)``; ``p`` within one float32 ulp of torch's sigmoid."""
        with np.errstate(over="ignore"):
            z = self._logits(X)
            p = (np.float32(1.0) / (np.float32(1.0) + np.exp(-z))).astype(np.float64)
        return np.stack([1.0 - p, p], axis=1)


def _fixed_order_linear(x, w, b):
    """``y[n, m] = b[m] + x[n, 0] w[m, 0] + x[n, 1] w[m, 1] + ...`` in float32, summed in that
    order (:mod:`safeinit.models.fixed_order`'s forward kernel; each product and sum rounded once,
    as there: numba fuses no multiply-add)."""
    y = np.broadcast_to(b, (x.shape[0], b.shape[0])).copy()
    for f in range(x.shape[1]):
        y += x[:, f:f + 1] * w[:, f]
    return y


def read_mlp(path) -> MLPScorer:
    """The :class:`MLPScorer` of a file of ``save_mlp``."""
    def tensors(payload):
        named = {f"state_dict.{k}": v for k, v in payload["state_dict"].items()}
        return dict(named, scaler_mean=payload["scaler_mean"], scaler_std=payload["scaler_std"])

    payload = read_weights_file(path, MLP_FILE_FORMAT, tensors)
    try:
        sd = payload["state_dict"]
        return MLPScorer(payload["scaler_mean"], payload["scaler_std"], sd["hidden.weight"],
                         sd["hidden.bias"], sd["output.weight"], sd["output.bias"])
    except (KeyError, TypeError, ValueError) as error:
        raise ModelFileError(Path(path), f"inconsistent content ({type(error).__name__}: "
                                         f"{error})") from None
