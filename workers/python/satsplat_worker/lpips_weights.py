"""LPIPS weights for `satsplat eval images --lpips DIR` (docs/eval.md, "LPIPS").

satsplat computes LPIPS (Zhang et al. 2018, v0.1, AlexNet) in C++ (src/eval/lpips.h) from a folder of .npy
arrays. This writes that folder from the two checkpoints LPIPS is made of, which a user fetches where they are
published (no weights ship with satsplat):

- torchvision's ImageNet AlexNet (`alexnet-owt-7be5be79.pth`): the convolutions features.{0,3,6,8,10};
- the lpips package's linear layers (`lpips/weights/v0.1/alex.pth`): lin{0..4}.model.1.weight.

    python -m satsplat_worker.lpips_weights --alexnet alexnet-owt-7be5be79.pth \
        --lin alex.pth --out lpips-alex

Output: lpips.json, convK_weight.npy (out x in*k*k, OIHW flattened), convK_bias.npy (1 x out) and linK.npy
(1 x channels), K = 1..5, float32, each written atomically.
"""

import argparse
import json
import os
import sys

import numpy as np

from .files import _atomic

# torchvision's AlexNet: the indices of the convolutions in `features`, and their (out, in, kernel).
ALEXNET_CONVS = ((0, 64, 3, 11), (3, 192, 64, 5), (6, 384, 192, 3), (8, 256, 384, 3), (10, 256, 256, 3))
FORMAT = {"format": "satsplat-lpips", "version": 1, "net": "alex"}


class WeightsError(Exception):
    pass


def _tensor(state, key, shape, source):
    if key not in state:
        raise WeightsError(f"{source}: has no {key}")
    array = state[key].detach().cpu().numpy() if hasattr(state[key], "detach") else np.asarray(state[key])
    if tuple(array.shape) != tuple(shape):
        raise WeightsError(f"{source}: {key} has shape {tuple(array.shape)}, expected {tuple(shape)}")
    if not np.isfinite(array).all():
        raise WeightsError(f"{source}: {key} holds a non-finite value")
    return array.astype(np.float32)


def _strip(state):
    """The keys of a state dict saved with or without a `module.` / `net.` prefix (DataParallel, lpips)."""
    out = {}
    for key, value in state.items():
        for prefix in ("module.", "net."):
            if key.startswith(prefix):
                key = key[len(prefix):]
        out[key] = value
    return out


def _write_npy(path, array):
    def write(tmp):
        with open(tmp, "wb") as f:
            np.lib.format.write_array(f, np.ascontiguousarray(array, dtype="<f4"), version=(1, 0),
                                      allow_pickle=False)

    _atomic(path, write)


def convert(alexnet_state, lin_state, out_dir, alexnet_source="alexnet", lin_source="lin"):
    """Writes the folder from two state dicts (name -> tensor or array)."""
    alex = _strip(alexnet_state)
    lin = _strip(lin_state)
    os.makedirs(out_dir, exist_ok=True)
    for k, (index, out, inp, kernel) in enumerate(ALEXNET_CONVS, start=1):
        w = _tensor(alex, f"features.{index}.weight", (out, inp, kernel, kernel), alexnet_source)
        b = _tensor(alex, f"features.{index}.bias", (out,), alexnet_source)
        l = _tensor(lin, f"lin{k - 1}.model.1.weight", (1, out, 1, 1), lin_source)
        if (l < 0).any():
            raise WeightsError(f"{lin_source}: lin{k - 1}.model.1.weight has a negative channel weight")
        _write_npy(os.path.join(out_dir, f"conv{k}_weight.npy"), w.reshape(out, -1))
        _write_npy(os.path.join(out_dir, f"conv{k}_bias.npy"), b.reshape(1, out))
        _write_npy(os.path.join(out_dir, f"lin{k}.npy"), l.reshape(1, out))

    def write_manifest(tmp):
        with open(tmp, "w") as f:
            json.dump(FORMAT, f, indent=2)
            f.write("\n")

    _atomic(os.path.join(out_dir, "lpips.json"), write_manifest)  # last: the folder is complete when it exists


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m satsplat_worker.lpips_weights", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--alexnet", required=True, help="torchvision AlexNet checkpoint (.pth)")
    parser.add_argument("--lin", required=True, help="lpips v0.1 linear layers for alex (.pth)")
    parser.add_argument("--out", required=True, help="folder to write")
    args = parser.parse_args(argv)
    import torch

    try:
        states = []
        for path in (args.alexnet, args.lin):
            try:
                states.append(torch.load(path, map_location="cpu", weights_only=True))
            except Exception as e:
                raise WeightsError(f"{path}: not a readable PyTorch checkpoint ({e})") from None
        convert(states[0], states[1], args.out, args.alexnet, args.lin)
    except WeightsError as e:
        print(f"lpips_weights: {e}", file=sys.stderr)
        return 1
    print(f"lpips_weights: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
