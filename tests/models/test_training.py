"""Training refuses a split without both classes, naming the config keys (issue 14.4)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from safeinit.datasets.run_shards import state_columns
from safeinit.models.training import train_classifier

TRAINING = yaml.safe_load((Path(__file__).parents[2] / "config.yaml").read_text())["training"]


def _runs(labels, n=3):
    rng = np.random.default_rng(0)
    df = pd.DataFrame(rng.normal(size=(len(labels), 5 * n)), columns=state_columns(n))
    df["label"] = labels
    return df


@pytest.mark.parametrize("labels", [[1, 0], [1] * 20], ids=["two runs", "one class"])
def test_split_without_both_classes_names_data_runs_and_validation_fraction(labels):
    with pytest.raises(ValueError, match=r"'data\.runs' and 'training\.validation_fraction'"):
        train_classifier(_runs(labels), 3, "logistic", TRAINING, "raw", random_state=0)


def test_split_with_both_classes_trains():
    model, report = train_classifier(_runs([0, 1] * 10), 3, "logistic", TRAINING, "raw", 0)
    assert report["dataset"]["validation_size"] == 4
