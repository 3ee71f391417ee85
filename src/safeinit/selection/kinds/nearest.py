"""``nearest``: an untrained reference selector that starts every vehicle as close as it can to
where it was proposed. The candidates are drawn in a box centred on the proposed starts, so their
mean over a run's candidates estimates the proposed start set; the score is minus the summed
squared distance of a candidate's positions from that mean (m^2). Registered to show what a
selector needs: this module and its name in ``selectors.learned``."""

import numpy as np

from safeinit.selection.selector_kind import SelectorKind


class NearestSelector:
    """Scores ``[R, L]`` of ``candidates[R, L, N, 3]``: higher for a start set nearer the
    candidates' mean position (headings are not compared)."""

    name = "nearest"

    def score(self, candidates, goals, fixed_mask=None) -> np.ndarray:
        positions = np.asarray(candidates, dtype=float)[..., :2]
        centre = positions.mean(axis=1, keepdims=True)
        return -((positions - centre) ** 2).sum(axis=(2, 3))


def build(context):
    return NearestSelector()


KINDS = (SelectorKind(name="nearest", data="none", seed_index=6, build=build,
                      summary="the candidate nearest the proposed starts (untrained)"),)
