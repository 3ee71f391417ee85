"""The networks' ``.pt`` files (safeinit.models.torch_common): one checksum, writer and reader for
the MLP (``safeinit-mlp/2``) and the set network (``safeinit-setnet/1``).

The files of ``tests/data/portable_models/`` were written before the two formats shared this
code (and are retrained to the same bytes by ``tests/core/test_portable.py``): read with today's
loaders and written again with today's writers they must give back the same bytes, so the
shared code writes exactly what the old code wrote and old files still load and verify.
"""

from pathlib import Path

import pytest
import torch

from safeinit import models
from safeinit.models.base import ModelFileError
from safeinit.models.mlp import MLP_FILE, load_mlp, mlp_checksum
from safeinit.models.set_network import (SET_NETWORK_FILE, is_set_network_file, load_set_network,
                                         save_set_network)
from safeinit.models.torch_common import CHECKSUM_KEY

COMMITTED = Path(__file__).parents[1] / "data" / "portable_models"


def test_old_mlp_file_loads_verifies_and_is_written_again_to_the_same_bytes(tmp_path):
    old = (COMMITTED / "mlp.pt").read_bytes()
    payload = torch.load(COMMITTED / "mlp.pt", weights_only=True)
    assert payload["format"] == "safeinit-mlp/2" and list(payload)[-1] == CHECKSUM_KEY
    assert payload[CHECKSUM_KEY] == MLP_FILE.checksum(payload) == mlp_checksum(payload)
    saved = load_mlp(COMMITTED / "mlp.pt")
    again = models.save_model(saved.model, tmp_path / "mlp.pt", history=saved.history)
    assert again.read_bytes() == old
    assert not is_set_network_file(COMMITTED / "mlp.pt")


def test_old_set_network_file_loads_verifies_and_is_written_again_to_the_same_bytes(tmp_path):
    old = (COMMITTED / "set_net.pt").read_bytes()
    payload = torch.load(COMMITTED / "set_net.pt", weights_only=True)
    assert payload["format"] == "safeinit-setnet/1" and list(payload)[-1] == CHECKSUM_KEY
    assert payload[CHECKSUM_KEY] == SET_NETWORK_FILE.checksum(payload)
    assert is_set_network_file(COMMITTED / "set_net.pt")
    again = save_set_network(load_set_network(COMMITTED / "set_net.pt"), tmp_path / "set_net.pt")
    assert again.read_bytes() == old
    assert type(models.load_model(again)).__name__ == "SetNetworkRanker"


@pytest.mark.parametrize("name, load", [("mlp.pt", load_mlp), ("set_net.pt", load_set_network)])
def test_both_formats_refuse_the_same_damage_naming_the_file(name, load, tmp_path):
    payload = torch.load(COMMITTED / name, weights_only=True)
    fmt = MLP_FILE if name == "mlp.pt" else SET_NETWORK_FILE
    with pytest.raises(ModelFileError, match="missing.pt: no such file"):
        load(tmp_path / "missing.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a torch file")
    with pytest.raises(ModelFileError, match="garbage.pt.*cannot be read as a safe torch file"):
        load(tmp_path / "garbage.pt")
    other = SET_NETWORK_FILE if fmt is MLP_FILE else MLP_FILE
    torch.save(dict(payload, format=other.name), tmp_path / "other.pt")
    with pytest.raises(ModelFileError, match=f"other.pt.*not a {fmt.name}"):
        load(tmp_path / "other.pt")
    edited = dict(payload, history=payload["history"][:-1])
    torch.save(edited, tmp_path / "edited.pt")
    with pytest.raises(ModelFileError, match="edited.pt.*does not match its checksum"):
        load(tmp_path / "edited.pt")
    broken = dict(payload, state_dict=dict(payload["state_dict"], extra=1.0))
    torch.save(broken, tmp_path / "broken.pt")
    with pytest.raises(ModelFileError, match="broken.pt.*inconsistent content.*not all tensors"):
        load(tmp_path / "broken.pt")
    # consistent (checksum recomputed) but with a missing weight: the names are checked
    state = dict(payload["state_dict"])
    state.pop(next(iter(state)))
    fewer = dict(payload, state_dict=state)
    fewer[CHECKSUM_KEY] = fmt.checksum(fewer)
    torch.save(fewer, tmp_path / "fewer.pt")
    with pytest.raises(ModelFileError, match="fewer.pt.*inconsistent content.*tensor names"):
        load(tmp_path / "fewer.pt")


def test_an_mlp_file_of_the_first_format_is_named_as_such(tmp_path):
    payload = dict(torch.load(COMMITTED / "mlp.pt", weights_only=True), format="safeinit-mlp/1")
    torch.save(payload, tmp_path / "old.pt")
    with pytest.raises(ModelFileError, match="old.pt: was written by an older safeinit"):
        load_mlp(tmp_path / "old.pt")
