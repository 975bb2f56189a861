"""Tiny random-weight models, built once per test run and saved to a temporary folder (no download), which the
tests load back through the worker's real loading path (python -m satsplat_worker --model DIR)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import tifffile

WORKER_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The tiny FLUX.2 model's text embedding width (the transformer's joint_attention_dim)...
TINY_TEXT_DIM = 32
# ...and the number of tokens of the prompt embeddings the tests pass instead of a text encoder.
TINY_PROMPT_TOKENS = 7
# The tiny CLIP's projection size: the embed output's length.
TINY_CLIP_DIM = 12
# A worker's start and one request on a tiny model take seconds; this bounds a hung worker.
WORKER_TIMEOUT_S = 120


def build_flux(folder):
    import torch
    from diffusers import (AutoencoderKLFlux2, FlowMatchEulerDiscreteScheduler, Flux2KleinPipeline,
                           Flux2Transformer2DModel)
    from safetensors.torch import save_file

    torch.manual_seed(0)
    # 4 VAE blocks: a scale factor of 8 as the real model; 4 latent channels, patchified 2 x 2 to 16.
    vae = AutoencoderKLFlux2(block_out_channels=(8, 8, 8, 8), layers_per_block=1, latent_channels=4,
                             norm_num_groups=4, sample_size=64)
    transformer = Flux2Transformer2DModel(patch_size=1, in_channels=16, num_layers=1, num_single_layers=1,
                                          attention_head_dim=16, num_attention_heads=2,
                                          joint_attention_dim=TINY_TEXT_DIM, timestep_guidance_channels=32,
                                          axes_dims_rope=(4, 4, 4, 4), guidance_embeds=False)
    pipe = Flux2KleinPipeline(scheduler=FlowMatchEulerDiscreteScheduler(), vae=vae, text_encoder=None,
                              tokenizer=None, transformer=transformer, is_distilled=True)
    pipe.save_pretrained(folder)
    embeds = os.path.join(folder, "prompt_embeds.safetensors")
    save_file({"prompt_embeds": torch.randn(1, TINY_PROMPT_TOKENS, TINY_TEXT_DIM)}, embeds)
    return embeds


def build_depth(folder):
    import torch
    from transformers import (DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config,
                              DPTImageProcessor)

    torch.manual_seed(0)
    backbone = Dinov2Config(image_size=28, patch_size=14, hidden_size=16, num_hidden_layers=2,
                            num_attention_heads=2, intermediate_size=32, out_features=["stage1", "stage2"],
                            reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=16, patch_size=14,
                                 neck_hidden_sizes=[8, 16], fusion_hidden_size=8, head_hidden_size=8,
                                 reassemble_factors=[1.0, 0.5])
    DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    DPTImageProcessor(size={"height": 28, "width": 28}, keep_aspect_ratio=True, ensure_multiple_of=14,
                      do_pad=False).save_pretrained(folder)


def build_clip(folder):
    import torch
    from transformers import CLIPImageProcessor, CLIPVisionConfig, CLIPVisionModelWithProjection

    torch.manual_seed(0)
    config = CLIPVisionConfig(image_size=32, patch_size=8, hidden_size=16, intermediate_size=32,
                              num_hidden_layers=2, num_attention_heads=2, projection_dim=TINY_CLIP_DIM)
    CLIPVisionModelWithProjection(config).save_pretrained(folder)
    CLIPImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}).save_pretrained(folder)


@pytest.fixture(scope="session")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    flux, depth, clip = root / "flux2-klein", root / "depth-anything-v2", root / "clip"
    embeds = build_flux(str(flux))
    build_depth(str(depth))
    build_clip(str(clip))
    return {"flux2-klein": str(flux), "prompt_embeds": embeds, "depth-anything-v2": str(depth),
            "clip": str(clip)}


def write_render(path, width, height, hole=True, seed=0):
    """A protocol input: 4 bands (RGB, alpha) Float32, a shadow-like dark band, and a hole (alpha 0, NaN)."""
    rng = np.random.default_rng(seed)
    img = np.empty((height, width, 4), np.float32)
    img[:, :, :3] = 0.6 + 0.1 * rng.random((height, width, 3))
    img[:, : width // 3, :3] *= 0.3  # the shadow
    img[:, :, 3] = 1.0
    if hole:
        img[: height // 4, -width // 4:, :3] = np.nan
        img[: height // 4, -width // 4:, 3] = 0.0
    tifffile.imwrite(path, img, photometric="rgb", planarconfig="contig", extrasamples=["unassalpha"])
    return path


class Worker:
    """python -m satsplat_worker as satsplat runs it: JSON lines on pipes, stderr kept for the messages."""

    def __init__(self, args, log_path):
        env = dict(os.environ)
        env["PYTHONPATH"] = WORKER_ROOT + os.pathsep + env.get("PYTHONPATH", "")
        self.log = open(log_path, "w+")
        self.proc = subprocess.Popen([sys.executable, "-m", "satsplat_worker", *args], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, text=True, env=env)
        self.next_id = 0

    def line(self):
        line = self.proc.stdout.readline()
        assert line, "the worker closed its stdout; its log:\n" + self.log_text()
        return json.loads(line)

    def request(self, **fields):
        self.next_id += 1
        fields["id"] = self.next_id
        self.proc.stdin.write(json.dumps(fields) + "\n")
        self.proc.stdin.flush()
        reply = self.line()
        assert reply["id"] == self.next_id
        return reply

    def log_text(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=WORKER_TIMEOUT_S)
        self.log.close()
        return self.proc.returncode


@pytest.fixture
def start_worker(tmp_path):
    workers = []

    def start(*args):
        w = Worker(list(args), str(tmp_path / f"worker{len(workers)}.log"))
        workers.append(w)
        return w

    yield start
    for w in workers:
        if w.proc.poll() is None:
            w.proc.kill()
            w.proc.wait()
        if not w.log.closed:
            w.log.close()
