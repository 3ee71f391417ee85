"""Choose the start set of a new scene with a learned selector; print JSON.

    python -m safeinit.cli.choose --scene scene.json --model safeinit-v6_r4-N4-interaction_gbm \\
        --alias newest --tracking-uri sqlite:///results/mlflow/mlflow.db

``scene.json``: ``{"starts": [[qx, qy, th], ...], "goals": [[gx, gy], ...], "fixed": [false,
...]}`` (m, rad; ``fixed`` optional, default none fixed). Instead of the registry, ``--model-file``
and ``--report`` load a selector from its files. Prints ``{"model", "version", "chosen",
"chosen_starts", "scores", "candidates", "online_ms", "load_ms"}``
(:func:`safeinit.selection.online_api.choose_starts`). Exit status 2 with a one-line error for an unknown
model or alias, a scene of the wrong shape or of another N than the model's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from safeinit.selection.online_api import (SceneError, SelectorNotFound, choose_starts,
                                           load_file_selector, load_registered_selector)
from safeinit.tracking import TrackingStoreError


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m safeinit.cli.choose",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--scene", required=True, help="JSON file with starts, goals, fixed")
    parser.add_argument("--model", help="registered model name")
    parser.add_argument("--alias", default=None, help="alias of the version (default newest)")
    parser.add_argument("--version", type=int, default=None, help="version (instead of alias)")
    parser.add_argument("--tracking-uri", default="sqlite:///results/mlflow/mlflow.db")
    parser.add_argument("--model-file", help="a selector's model file instead of the registry")
    parser.add_argument("--report", help="the report JSON beside --model-file")
    parser.add_argument("--grid", help="value grid .npz (interaction features; default: the "
                                       "setting's grid beside the store)")
    parser.add_argument("--candidates", type=int, default=10, help="L, candidates to draw")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--box-xy", type=float, default=3.0, help="candidate box half-width [m]")
    parser.add_argument("--box-heading", type=float, default=float(np.pi / 5.0),
                        help="candidate box heading half-width [rad]")
    args = parser.parse_args(argv)


    try:
        scene = json.loads(Path(args.scene).read_text())
        if not isinstance(scene, dict) or not {"starts", "goals"} <= set(scene):
            raise SceneError(f"{args.scene}: expected an object with 'starts' and 'goals'")
        if args.model_file:
            if not args.report:
                raise SceneError("--model-file needs --report (the selector's report JSON)")
            selector = load_file_selector(args.model_file, args.report, grid=args.grid)
        elif args.model:
            selector = load_registered_selector(args.tracking_uri, args.model, alias=args.alias,
                                                version=args.version, grid=args.grid)
        else:
            raise SceneError("give --model (registry) or --model-file and --report")
        choice = choose_starts(scene["starts"], scene["goals"], scene.get("fixed"), selector,
                               n_candidates=args.candidates, seed=args.seed, box_xy=args.box_xy,
                               box_heading=args.box_heading)
    except (SceneError, SelectorNotFound, TrackingStoreError, FileNotFoundError,
            json.JSONDecodeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    out = {"model": selector.source, "version": selector.version, **choice.to_dict(),
           "load_ms": round(selector.load_ms, 3)}
    out["online_ms"] = round(out["online_ms"], 3)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
