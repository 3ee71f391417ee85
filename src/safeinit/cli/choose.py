"""Choose the start set of a new scene with a learned selector; print JSON.

    safeinit choose --scene scene.json --model safeinit-v6_r4-N4-interaction_gbm \\
        --alias newest --tracking-uri sqlite:///results/mlflow/mlflow.db

``scene.json``: ``{"starts": [[qx, qy, th], ...], "goals": [[gx, gy], ...], "fixed": [false,
...]}`` (m, rad; ``fixed`` optional, default none fixed). Instead of the registry, ``--model-file``
and ``--report`` load a selector of any kind from its files. Prints ``{"model", "version",
"chosen", "chosen_starts", "scores", "candidates", "online_ms", "load_ms"}``
(:func:`safeinit.selection.online_api.choose_starts`). Exit status 2 with a one-line error for an
unknown model or alias, a scene of the wrong shape or of another N than the model's, and a scene
the selector cannot judge: starts or goals outside the training arena, or two vehicles starting
closer than the danger radius (:mod:`safeinit.selection.online_api`). Also ``python -m
safeinit.cli.choose``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from safeinit.core.io import DataFileError
from safeinit.selection.online_api import (DEFAULT_CANDIDATES, SceneError, SelectorNotFound,
                                           choose_starts, load_file_selector,
                                           load_registered_selector)
from safeinit.tracking import TrackingStoreError

#: the candidate box of the evaluation protocol (``candidates.box_xy`` m, ``box_heading`` rad)
DEFAULT_BOX_XY = 3.0
DEFAULT_BOX_HEADING = 0.6283185307179586  # pi / 5


def parser() -> argparse.ArgumentParser:
    """The command's flags, each with its help and default."""
    parser = argparse.ArgumentParser(prog="safeinit choose", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--scene", required=True,
                        help="JSON file with starts [[qx, qy, th], ...] (m, rad), goals "
                             "[[gx, gy], ...] (m) and optional fixed [bool, ...]")
    parser.add_argument("--model", help="registered model name, e.g. "
                                        "safeinit-v6_r4-N4-interaction_gbm (from the registry)")
    parser.add_argument("--alias", default=None,
                        help="alias of the registered version; None means 'newest'")
    parser.add_argument("--version", type=int, default=None,
                        help="registered version number (instead of --alias)")
    parser.add_argument("--tracking-uri", default="sqlite:///results/mlflow/mlflow.db",
                        help="the MLflow store that holds the registry: the config's "
                             "mlflow.tracking_uri (sqlite:///<output_dir>/mlflow/mlflow.db)")
    parser.add_argument("--model-file", help="a selector's model file (.pt or .skops) instead of "
                                             "the registry")
    parser.add_argument("--report", help="the selector's report JSON beside --model-file")
    parser.add_argument("--grid", help="value grid .npz (interaction and set features); None "
                                       "means the setting's grid beside the output folder")
    parser.add_argument("--danger-radius", type=float, default=None,
                        help="danger radius R_c (m) for the start-distance check, for a model "
                             "that records none; None means the model's, its run's or its grid's")
    parser.add_argument("--candidates", type=int, default=DEFAULT_CANDIDATES,
                        help="L, the number of candidate start sets to draw and score")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the candidates' draw (numpy SeedSequence): the same scene "
                             "and seed give the same candidates and choice")
    parser.add_argument("--box-xy", type=float, default=DEFAULT_BOX_XY,
                        help="half-width of the candidate box about each proposed start (m)")
    parser.add_argument("--box-heading", type=float, default=DEFAULT_BOX_HEADING,
                        help="half-width of the candidate box in heading (rad)")
    return parser


def main(argv=None) -> int:
    args = parser().parse_args(argv)



    try:
        scene = json.loads(Path(args.scene).read_text())
        if not isinstance(scene, dict) or not {"starts", "goals"} <= set(scene):
            raise SceneError(f"{args.scene}: expected an object with 'starts' and 'goals'")
        if args.model_file:
            if not args.report:
                raise SceneError("--model-file needs --report (the selector's report JSON)")
            selector = load_file_selector(args.model_file, args.report, grid=args.grid,
                                          danger_radius=args.danger_radius)
        elif args.model:
            selector = load_registered_selector(args.tracking_uri, args.model, alias=args.alias,
                                                version=args.version, grid=args.grid,
                                                danger_radius=args.danger_radius)
        else:
            raise SceneError("give --model (registry) or --model-file and --report")
        choice = choose_starts(scene["starts"], scene["goals"], scene.get("fixed"), selector,
                               n_candidates=args.candidates, seed=args.seed, box_xy=args.box_xy,
                               box_heading=args.box_heading)
    except (SceneError, SelectorNotFound, TrackingStoreError, DataFileError, FileNotFoundError,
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
