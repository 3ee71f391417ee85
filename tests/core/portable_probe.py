"""Train and score every kind of safeinit model on small synthetic data; print one JSON object of
SHA-256 digests (saved model files, predictions, features).

Run in a fresh interpreter by ``tests/core/test_portable.py`` under environments that ask the
libraries for other CPU kernels (the choices another machine would make); the digests must not
change. ``python tests/core/portable_probe.py OUT_DIR [THREADS]``; with ``--write DIR`` it also writes
the two network files that ``tests/data/portable_models/`` commits.
"""

import hashlib
import json
import sys
from pathlib import Path

from safeinit import models
from safeinit.features import paper_map as features  # safeinit first: it pins the kernels before torch loads
from safeinit.sim.scenarios import ScenarioParams, training_runs
from safeinit.models.set_network import SetNetworkRanker, save_set_network

# after safeinit, which pins the CPU kernels of numpy and torch before they load
import numpy as np

N_VEHICLES = 4


def digest(array_or_bytes) -> str:
    data = array_or_bytes if isinstance(array_or_bytes, bytes) else \
        np.ascontiguousarray(array_or_bytes).tobytes()
    return hashlib.sha256(data).hexdigest()[:16]


def paper_data(seed: int = 11):
    """Paper features ``[300, 5N]`` of training draws (numpy's cos, sin, arctan2, hypot) and a
    label from a smooth rule of them."""
    rng = np.random.default_rng(seed)
    states, goals = _training_scenes(rng)
    X = features.feature_vector(states, goals, "cos_sin")
    y = (X[:, 0] - 0.3 * X[:, 1] + 0.2 * X[:, 5] + rng.normal(scale=0.5, size=len(X)) > 0)
    return X, y.astype(int)


def _training_scenes(rng):
    import yaml

    config = yaml.safe_load((Path(__file__).resolve().parents[2] / "config.yaml").read_text())
    params = ScenarioParams.from_config(config)
    return training_runs(rng, N_VEHICLES, 300, params)


def set_data(seed: int = 5):
    """Random set-feature rows of 40 scenes x 4 candidates and a success label."""
    rng = np.random.default_rng(seed)
    width = N_VEHICLES * 6 + N_VEHICLES ** 2 * 13
    X = rng.normal(size=(160, width))
    y = (X[:, 0] + X[:, 30] * X[:, 31] + rng.normal(scale=0.5, size=160) > 0).astype(int)
    return X, y, np.repeat(np.arange(40), 4)


def _weights(module) -> str:
    """Digest of a torch module's tensors (the file also records the thread count)."""
    return digest(b"".join(t.detach().numpy().tobytes() for t in module.state_dict().values()))


def main(out: Path, threads: int, write: Path | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    X, y = paper_data()
    result = {"paper_features": digest(X)}
    train, val = models.validation_split(len(y), 0.2, 21)
    built = {"mlp": models.TorchMLPClassifier(hidden_units=5, epochs=6, batch_size=32,
                                              torch_threads=threads, validation_fraction=0.2,
                                              random_state=21),
             "logistic": models.logistic_baseline(C=0.5, random_state=21),
             "gbm": models.gradient_boosting_baseline(n_estimators=3, max_depth=2,
                                                      random_state=21)}
    for kind, model in built.items():
        history = models.fit_on_split(model, X, y, train, val)
        path = models.save_model(model, out / f"{kind}{models.MODEL_FILE_SUFFIXES[kind]}",
                                 history=history)
        result[f"{kind}_file"] = digest(path.read_bytes())
        if kind == "mlp":
            result["mlp_weights"] = _weights(model.torch_module())
        result[f"{kind}_proba"] = digest(model.predict_proba(X))
    S, t, groups = set_data()
    net = SetNetworkRanker(hidden_units=8, edge_units=6, epochs=3, batch_groups=8,
                           torch_threads=threads, random_state=5, loss="listwise")
    net.fit(S, t, groups, X_val=S[:40], y_val=t[:40], groups_val=groups[:40])
    path = save_set_network(net, out / "set_net.pt")
    result["set_net_file"] = digest(path.read_bytes())
    result["set_net_weights"] = _weights(net.network_)
    result["set_net_scores"] = digest(net.decision_function(S))
    result["set_net_torch_scores"] = digest(net.torch_decision_function(S))
    if write is not None:
        write.mkdir(parents=True, exist_ok=True)
        (write / "mlp.pt").write_bytes((out / "mlp.pt").read_bytes())
        (write / "set_net.pt").write_bytes(path.read_bytes())
    return result


if __name__ == "__main__":
    args = sys.argv[1:]
    target = None
    if "--write" in args:
        k = args.index("--write")
        target = Path(args[k + 1])
        del args[k:k + 2]
    print(json.dumps(main(Path(args[0]), int(args[1]) if len(args) > 1 else 1, target),
                     sort_keys=True))
