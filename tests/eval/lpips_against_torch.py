"""LPIPS in C++ (satsplat eval images --lpips) against the same distance in PyTorch (ctest eval/LpipsAgainstTorch).

Builds random AlexNet and lpips linear checkpoints in torchvision's and lpips' key layouts, converts them with
satsplat_worker.lpips_weights, computes LPIPS v0.1 (eq. 1 of Zhang et al. 2018, the lpips package's
ScalingLayer, normalize_tensor and spatial mean) with torch.nn.functional on pairs of 8-bit PNGs, runs
`satsplat eval images --lpips` on the same files and compares. Usage: python lpips_against_torch.py SATSPLAT_EXE
WORK_DIR. Exit 0 when every image agrees within 1e-4 relative."""

import json
import os
import subprocess
import sys

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

from satsplat_worker.lpips_weights import ALEXNET_CONVS, convert

SHIFT = torch.tensor([-0.030, -0.088, -0.188]).view(1, 3, 1, 1)
SCALE = torch.tensor([0.458, 0.448, 0.450]).view(1, 3, 1, 1)
RELATIVE_TOLERANCE = 1e-4


def random_states(seed):
    g = torch.Generator().manual_seed(seed)
    alex, lin = {}, {}
    for k, (index, out, inp, kernel) in enumerate(ALEXNET_CONVS):
        fan_in = inp * kernel * kernel
        alex[f"features.{index}.weight"] = torch.randn(out, inp, kernel, kernel, generator=g) * (2.0 / fan_in) ** 0.5
        alex[f"features.{index}.bias"] = torch.randn(out, generator=g) * 0.1
        lin[f"lin{k}.model.1.weight"] = torch.rand(1, out, 1, 1, generator=g)
    # torchvision's classifier is in the checkpoint too; the converter ignores it
    alex["classifier.1.weight"] = torch.zeros(4, 4)
    return alex, lin


def lpips_torch(alex, lin, a, b):
    """a, b: float64 (H, W, 3) on [0, 1]."""
    def features(x):
        x = torch.from_numpy(x).permute(2, 0, 1).unsqueeze(0).double()
        x = (2 * x - 1 - SHIFT.double()) / SCALE.double()
        outs = []
        for k, (index, out, inp, kernel) in enumerate(ALEXNET_CONVS):
            if k in (1, 2):
                x = F.max_pool2d(x, kernel_size=3, stride=2)
            stride, pad = (4, 2) if k == 0 else (1, kernel // 2)
            x = F.relu(F.conv2d(x, alex[f"features.{index}.weight"].double(), alex[f"features.{index}.bias"].double(),
                                stride=stride, padding=pad))
            outs.append(x)
        return outs

    total = 0.0
    for k, (fa, fb) in enumerate(zip(features(a), features(b))):
        na = fa / (torch.sqrt((fa ** 2).sum(dim=1, keepdim=True)) + 1e-10)
        nb = fb / (torch.sqrt((fb ** 2).sum(dim=1, keepdim=True)) + 1e-10)
        d = F.conv2d((na - nb) ** 2, lin[f"lin{k}.model.1.weight"].double())
        total += d.mean().item()
    return total


def main():
    exe, work = sys.argv[1], sys.argv[2]
    os.makedirs(work, exist_ok=True)
    alex, lin = random_states(7)
    weights = os.path.join(work, "weights")
    convert(alex, lin, weights)
    pred, ref = os.path.join(work, "pred"), os.path.join(work, "ref")
    os.makedirs(pred, exist_ok=True)
    os.makedirs(ref, exist_ok=True)
    rng = np.random.default_rng(3)
    expected = {}
    # sizes: odd, not square, the smallest the network takes, and a larger one
    for i, (h, w, noise) in enumerate([(64, 64, 0.05), (67, 93, 0.2), (31, 31, 0.1), (160, 128, 0.02)]):
        yy, xx = np.mgrid[0:h, 0:w]
        base = np.stack([0.5 + 0.4 * np.sin(xx / (3 + c) + yy / 5) for c in range(3)], axis=2)
        a = np.clip(base + noise * rng.standard_normal(base.shape), 0, 1)
        b = np.clip(base + noise * rng.standard_normal(base.shape), 0, 1)
        a8, b8 = np.round(a * 255).astype(np.uint8), np.round(b * 255).astype(np.uint8)
        name = f"view_{i}.png"
        Image.fromarray(a8, "RGB").save(os.path.join(pred, name))
        Image.fromarray(b8, "RGB").save(os.path.join(ref, name))
        expected[name] = lpips_torch(alex, lin, a8 / 255.0, b8 / 255.0)
    report = os.path.join(work, "report.json")
    subprocess.run([exe, "eval", "images", "--pred", pred, "--ref", ref, "--lpips", weights, "--json", report],
                   check=True)
    with open(report) as f:
        got = {im["name"]: im["lpips"] for im in json.load(f)["images"]}
    bad = 0
    for name, want in sorted(expected.items()):
        rel = abs(got[name] - want) / max(abs(want), 1e-12)
        print(f"{name}: satsplat {got[name]:.8f} torch {want:.8f} relative difference {rel:.2e}")
        if not rel <= RELATIVE_TOLERANCE:
            bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
