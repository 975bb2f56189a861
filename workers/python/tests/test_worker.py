"""The Python worker through its real entry point (python -m satsplat_worker) on tiny random-weight models."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import tifffile

from conftest import WORKER_ROOT, WORKER_TIMEOUT_S, write_render
from tiny_models import TINY_CLIP_DIM

PROMPT = "Restored satellite photo"


def outputs_in(folder):
    return sorted(n for n in os.listdir(folder) if not n.endswith(".log"))


def test_flux2_klein_handshake_and_refine(models, start_worker, tmp_path):
    w = start_worker("--backend", "flux2-klein", "--model", models["flux2-klein"], "--device", "cpu")
    hs = w.line()
    assert hs == {"protocol": "satsplat-worker", "version": 1, "backend": "flux2-klein",
                  "capabilities": ["refine"]}
    src = write_render(str(tmp_path / "v001.tif"), 72, 60)
    # A size that is no multiple of 16 and below the pipeline's 64 px: generated larger, resampled back.
    reply = w.request(op="refine", input=src, output=str(tmp_path / "r001.tif"), prompt=PROMPT, seed=7,
                      width=50, height=40)
    assert reply["ok"], reply
    assert reply["output"] == str(tmp_path / "r001.tif") and reply["seconds"] >= 0
    out = tifffile.imread(reply["output"])
    assert out.shape == (40, 50, 3) and out.dtype == np.float32
    assert np.isfinite(out).all() and out.min() >= 0 and out.max() <= 1
    # The same seed gives the same image; another seed another one.
    again = w.request(op="refine", input=src, output=str(tmp_path / "r002.tif"), prompt=PROMPT, seed=7,
                      width=50, height=40)
    other = w.request(op="refine", input=src, output=str(tmp_path / "r003.tif"), prompt=PROMPT, seed=8,
                      width=50, height=40)
    assert again["ok"] and other["ok"]
    np.testing.assert_array_equal(tifffile.imread(again["output"]), out)
    assert not np.array_equal(tifffile.imread(other["output"]), out)
    # The prompt was encoded once and the text encoder freed: another prompt is refused.
    assert "the text encoder is freed" in w.log_text()
    changed = w.request(op="refine", input=src, output=str(tmp_path / "r9.tif"), prompt="another", seed=1,
                        width=50, height=40)
    assert not changed["ok"] and "--keep-text-encoder" in changed["error"]
    # No temporary file is left beside the outputs.
    assert outputs_in(tmp_path) == ["r001.tif", "r002.tif", "r003.tif", "v001.tif"]
    # An op the backend lacks and an unreadable input: ok false, the worker goes on.
    bad_op = w.request(op="depth", input=src, output=str(tmp_path / "d.tif"), width=50, height=40)
    assert not bad_op["ok"] and "cannot 'depth'" in bad_op["error"]
    missing = w.request(op="refine", input=str(tmp_path / "none.tif"), output=str(tmp_path / "r4.tif"),
                        prompt=PROMPT, seed=1, width=50, height=40)
    assert not missing["ok"] and "none.tif: does not exist" in missing["error"]
    assert not os.path.exists(tmp_path / "r4.tif")
    shutdown = w.request(op="shutdown")
    assert shutdown["ok"]
    assert w.close() == 0


def test_flux2_klein_with_prompt_embeds_needs_no_text_encoder(models, start_worker, tmp_path):
    w = start_worker("--backend", "flux2-klein", "--model", models["flux2-klein-no-text-encoder"],
                     "--prompt-embeds", models["prompt_embeds"])
    assert w.line()["backend"] == "flux2-klein"
    src = write_render(str(tmp_path / "v.tif"), 64, 64, hole=False)
    # Any prompt: the embeddings given stand for it.
    for n, prompt in enumerate(("one", "two")):
        reply = w.request(op="refine", input=src, output=str(tmp_path / f"r{n}.tif"), prompt=prompt, seed=3,
                          width=80, height=64)
        assert reply["ok"], reply
        assert tifffile.imread(reply["output"]).shape == (64, 80, 3)
    assert w.close() == 0


def test_depth_anything_v2_depth(models, start_worker, tmp_path):
    w = start_worker("--backend", "depth-anything-v2", "--model", models["depth-anything-v2"])
    assert w.line()["capabilities"] == ["depth"]
    src = write_render(str(tmp_path / "v.tif"), 45, 33)
    reply = w.request(op="depth", input=src, output=str(tmp_path / "d.tif"), width=45, height=33)
    assert reply["ok"], reply
    # Depth Anything V2's relative model predicts inverse depth.
    assert reply["depth_kind"] == "disparity"
    d = tifffile.imread(reply["output"])
    assert d.shape == (33, 45) and d.dtype == np.float32 and np.isfinite(d).all()
    assert d.std() > 0  # a map, not a constant
    assert w.close() == 0


def test_clip_embed(models, start_worker, tmp_path):
    w = start_worker("--backend", "clip", "--model", models["clip"])
    assert w.line()["capabilities"] == ["embed"]
    a = w.request(op="embed", input=write_render(str(tmp_path / "a.tif"), 40, 40, seed=1),
                  output=str(tmp_path / "a.npy"))
    b = w.request(op="embed", input=write_render(str(tmp_path / "b.tif"), 40, 40, hole=False, seed=2),
                  output=str(tmp_path / "b.npy"))
    assert a["ok"] and b["ok"], (a, b)
    fa, fb = np.load(a["output"]), np.load(b["output"])
    assert fa.shape == (TINY_CLIP_DIM,) and fa.dtype == np.dtype("<f4") and np.isfinite(fa).all()
    assert not np.allclose(fa, fb)  # the features depend on the image
    assert w.close() == 0


def run_worker(*args):
    env = dict(os.environ, PYTHONPATH=WORKER_ROOT)
    return subprocess.run([sys.executable, "-m", "satsplat_worker", *args], stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, env=env, timeout=WORKER_TIMEOUT_S)


def test_missing_model_folder_is_a_clear_error_before_the_handshake(tmp_path):
    missing = str(tmp_path / "no-such-model")
    for backend in ("flux2-klein", "depth-anything-v2", "clip"):
        r = run_worker("--backend", backend, "--model", missing)
        assert r.returncode == 2
        assert r.stdout == ""  # no handshake
        assert r.stderr.strip().splitlines()[-1] == f"satsplat_worker: {missing}: the model folder does not exist"


def test_a_folder_of_another_model_is_a_clear_error(models, tmp_path):
    r = run_worker("--backend", "flux2-klein", "--model", models["clip"])
    assert r.returncode == 2 and r.stdout == ""
    assert "has no model_index.json" in r.stderr.strip().splitlines()[-1]
    r = run_worker("--backend", "clip", "--model", models["depth-anything-v2"])
    assert r.returncode == 2 and r.stdout == ""
    assert "holds a 'depth_anything' model, not a CLIP model" in r.stderr.strip().splitlines()[-1]


def test_flux2_klein_without_text_encoder_needs_prompt_embeds(models):
    r = run_worker("--backend", "flux2-klein", "--model", models["flux2-klein-no-text-encoder"], "--device", "cpu")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines()[-1] == (
        f"satsplat_worker: {models['flux2-klein-no-text-encoder']}: has no text_encoder or tokenizer; give the "
        "prompt's embeddings with --prompt-embeds FILE")


@pytest.mark.skipif(not os.environ.get("SATSPLAT_EXE"), reason="SATSPLAT_EXE (the satsplat binary) not given")
def test_eval_images_takes_fid_and_cmmd_from_the_clip_worker(models, tmp_path):
    """satsplat eval images --embed-worker with this worker's clip backend on the tiny CLIP: the embeddings of
    every prediction and reference give FID-CLIP and CMMD; a folder against itself gives 0."""
    from PIL import Image

    rng = np.random.default_rng(5)
    for sub in ("pred", "ref"):
        os.makedirs(tmp_path / sub)
    for i in range(3):
        ref = (rng.random((48, 48, 3)) * 255).astype(np.uint8)
        pred = np.clip(ref.astype(int) + rng.integers(-60, 60, ref.shape), 0, 255).astype(np.uint8)
        Image.fromarray(ref).save(tmp_path / "ref" / f"v{i}.png")
        Image.fromarray(pred).save(tmp_path / "pred" / f"v{i}.png")
    worker = f"{sys.executable} -m satsplat_worker --backend clip --device cpu"
    env = dict(os.environ, PYTHONPATH=WORKER_ROOT)

    def run(pred, out):
        return subprocess.run([os.environ["SATSPLAT_EXE"], "eval", "images", "--pred", str(pred), "--ref",
                               str(tmp_path / "ref"), "--embed-worker", worker, "--embed-model", models["clip"],
                               "--embed-log", str(tmp_path / "worker.log"), "--json", str(out)],
                              capture_output=True, text=True, env=env, timeout=WORKER_TIMEOUT_S)

    r = run(tmp_path / "pred", tmp_path / "r.json")
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "r.json") as f:
        report = json.load(f)
    assert report["features"] == {"pred": 3, "ref": 3}
    assert report["fid_clip"] > 0 and report["cmmd"] > 0
    r = run(tmp_path / "ref", tmp_path / "self.json")
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "self.json") as f:
        same = json.load(f)
    assert abs(same["fid_clip"]) < 1e-6 and abs(same["cmmd"]) < 1e-9
