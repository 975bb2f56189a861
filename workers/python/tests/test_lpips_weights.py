"""The LPIPS weights converter (satsplat_worker.lpips_weights): the folder satsplat eval images --lpips reads."""

import json
import os

import numpy as np
import pytest
import torch

from satsplat_worker.lpips_weights import ALEXNET_CONVS, WeightsError, convert, main


def states(seed=0):
    g = torch.Generator().manual_seed(seed)
    alex = {"classifier.1.weight": torch.zeros(2, 2)}
    lin = {}
    for k, (index, out, inp, kernel) in enumerate(ALEXNET_CONVS):
        alex[f"features.{index}.weight"] = torch.randn(out, inp, kernel, kernel, generator=g)
        alex[f"features.{index}.bias"] = torch.randn(out, generator=g)
        lin[f"lin{k}.model.1.weight"] = torch.rand(1, out, 1, 1, generator=g)
    return alex, lin


def test_the_folder_holds_every_layer_flattened_in_oihw_order(tmp_path):
    alex, lin = states()
    convert(alex, {"net." + k: v for k, v in lin.items()}, str(tmp_path / "w"))  # a prefix is stripped
    with open(tmp_path / "w" / "lpips.json") as f:
        assert json.load(f) == {"format": "satsplat-lpips", "version": 1, "net": "alex"}
    for k, (index, out, inp, kernel) in enumerate(ALEXNET_CONVS, start=1):
        w = np.load(tmp_path / "w" / f"conv{k}_weight.npy")
        assert w.shape == (out, inp * kernel * kernel) and w.dtype == np.float32
        np.testing.assert_array_equal(w, alex[f"features.{index}.weight"].numpy().reshape(out, -1))
        assert np.load(tmp_path / "w" / f"conv{k}_bias.npy").shape == (1, out)
        np.testing.assert_array_equal(np.load(tmp_path / "w" / f"lin{k}.npy")[0],
                                      lin[f"lin{k - 1}.model.1.weight"].numpy().reshape(-1))


def test_wrong_shapes_missing_keys_and_negative_weights_are_refused_naming_them(tmp_path):
    alex, lin = states()
    bad = dict(alex, **{"features.3.weight": torch.zeros(192, 64, 3, 3)})
    with pytest.raises(WeightsError, match=r"features.3.weight has shape \(192, 64, 3, 3\)"):
        convert(bad, lin, str(tmp_path / "a"))
    with pytest.raises(WeightsError, match="has no lin4.model.1.weight"):
        convert(alex, {k: v for k, v in lin.items() if not k.startswith("lin4")}, str(tmp_path / "b"))
    neg = dict(lin, **{"lin0.model.1.weight": -torch.ones(1, 64, 1, 1)})
    with pytest.raises(WeightsError, match="negative channel weight"):
        convert(alex, neg, str(tmp_path / "c"))
    for folder in ("a", "b", "c"):  # nothing that looks complete
        assert not (tmp_path / folder / "lpips.json").exists()


def test_the_command_converts_checkpoints_and_names_an_unreadable_one(tmp_path, capsys):
    alex, lin = states()
    torch.save(alex, tmp_path / "alex.pth")
    torch.save(lin, tmp_path / "lin.pth")
    assert main(["--alexnet", str(tmp_path / "alex.pth"), "--lin", str(tmp_path / "lin.pth"),
                 "--out", str(tmp_path / "out")]) == 0
    assert os.path.exists(tmp_path / "out" / "lpips.json")
    (tmp_path / "junk.pth").write_bytes(b"not a checkpoint")
    assert main(["--alexnet", str(tmp_path / "junk.pth"), "--lin", str(tmp_path / "lin.pth"),
                 "--out", str(tmp_path / "out2")]) == 1
    assert "junk.pth: not a readable PyTorch checkpoint" in capsys.readouterr().err
