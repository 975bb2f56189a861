"""The model backends of the Python worker (docs/formats.md, "The worker protocol", "Python worker").

Each backend loads its model from a local folder at start (offline: local_files_only=True, HF_HUB_OFFLINE=1)
and answers requests through ``answer(request)``, which writes the request's output atomically and returns the
reply's depth_kind (None for other ops). A folder that does not hold the model is a ModelError at start, before
the handshake.
"""

import json
import os
import sys

import numpy as np

from . import files
from .protocol import RequestError

# FLUX.2 [klein] is step-distilled: 4 steps, no classifier-free guidance (guidance 1), as its model card runs it.
FLUX_DEFAULT_STEPS = 4
FLUX_DEFAULT_GUIDANCE = 1.0
# The pipeline generates at most this many pixels (its conditioning images are shrunk to this area; the paper
# refines 1024 x 1024 views): a larger request is generated at this area and resampled to the requested size...
FLUX_MAX_PIXELS = 1024 * 1024
# ...and refuses conditioning images below this size on either side: a smaller request is generated at this size.
FLUX_MIN_SIDE_PX = 64
# Components a FLUX.2 [klein] folder may leave out (null in model_index.json) when --prompt-embeds is given.
FLUX_OPTIONAL_COMPONENTS = ("text_encoder", "tokenizer")
# A tensor of this name in a safetensors file given with --prompt-embeds stands for the prompt's embeddings.
PROMPT_EMBEDS_KEY = "prompt_embeds"


class ModelError(Exception):
    """The model folder cannot be used (missing, not this backend's model, ...): the worker exits before its
    handshake with this message."""


def _torch_device(spec):
    import torch

    if spec is None:
        return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")
    device = torch.device(spec)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ModelError(f"--device {spec}: CUDA is not available to this worker")
    return device


def _check_folder(model_dir, marker):
    if not os.path.isdir(model_dir):
        raise ModelError(f"{model_dir}: the model folder does not exist")
    if not os.path.isfile(os.path.join(model_dir, marker)):
        raise ModelError(f"{model_dir}: has no {marker}; is it a model folder of this backend?")


def _check_model_type(model_dir, allowed, what):
    """Reads the folder's config.json: a model of another type (which transformers would load with random
    weights for the missing parts) is a ModelError."""
    try:
        with open(os.path.join(model_dir, "config.json"), encoding="utf-8") as f:
            model_type = json.load(f).get("model_type")
    except ValueError as e:
        raise ModelError(f"{model_dir}/config.json: is not JSON ({e})") from None
    if model_type not in allowed:
        raise ModelError(f"{model_dir}: holds a '{model_type}' model, not {what} (model_type "
                         + " or ".join(f"'{t}'" for t in allowed) + ")")


def _load_processor_and_model(model_dir, processor_class, model_class, what, device):
    """A transformers image processor and model from a local folder (no hub access), the model on `device` in
    eval mode; a folder they cannot load from is a ModelError naming it."""
    try:
        processor = processor_class.from_pretrained(model_dir, local_files_only=True)
        model = model_class.from_pretrained(model_dir, local_files_only=True)
    except Exception as e:
        raise ModelError(f"{model_dir}: cannot load {what}: {type(e).__name__}: {e}") from None
    return processor, model.to(device).eval()


def _resize(array_hwc, width, height):
    """Resamples a float (H, W, C) array to (height, width, C): area-averaged when shrinking (antialiased
    bilinear), bilinear when enlarging."""
    import torch
    import torch.nn.functional as F

    if array_hwc.shape[0] == height and array_hwc.shape[1] == width:
        return array_hwc
    t = torch.from_numpy(np.ascontiguousarray(array_hwc, dtype=np.float32)).permute(2, 0, 1)[None]
    t = F.interpolate(t, size=(height, width), mode="bilinear", align_corners=False, antialias=True)
    return t[0].permute(1, 2, 0).numpy()


def _require_size(request):
    if request["width"] <= 0 or request["height"] <= 0:
        raise RequestError(f"'{request['op']}' needs a positive width and height, "
                           f"got {request['width']}x{request['height']}")


class Flux2KleinBackend:
    """``refine`` with diffusers' Flux2KleinPipeline: the render is the conditioning (reference) image of the
    pipeline, the prompt the request's. The pipeline has no img2img strength: FLUX.2 conditions on the image
    through its reference tokens, which is how the paper passes the shadow-cast render ("passed as a
    conditioning input alongside a text prompt")."""

    name = "flux2-klein"
    capabilities = ("refine",)

    def __init__(self, model_dir, device=None, steps=FLUX_DEFAULT_STEPS, guidance=FLUX_DEFAULT_GUIDANCE,
                 prompt_embeds=None, keep_text_encoder=False):
        _check_folder(model_dir, "model_index.json")
        absent = {}
        try:
            with open(os.path.join(model_dir, "model_index.json"), encoding="utf-8") as f:
                index = json.load(f)
        except ValueError as e:
            raise ModelError(f"{model_dir}/model_index.json: is not JSON ({e})") from None
        for component in FLUX_OPTIONAL_COMPONENTS:
            entry = index.get(component)
            if entry is None or (isinstance(entry, list) and None in entry):
                absent[component] = None
        if absent and prompt_embeds is None:
            raise ModelError(f"{model_dir}: has no " + " or ".join(absent) + "; give the prompt's embeddings "
                             "with --prompt-embeds FILE")
        import torch

        try:
            from diffusers import Flux2KleinPipeline
        except ImportError as e:
            raise ModelError(f"this diffusers has no Flux2KleinPipeline ({e})") from None
        self.device = _torch_device(device)
        # bf16 on a GPU (the model's own precision), fp32 on a CPU (bf16 matmuls are slow or missing there).
        self.dtype = torch.bfloat16 if self.device.type == "cuda" else torch.float32
        try:
            pipe = Flux2KleinPipeline.from_pretrained(model_dir, torch_dtype=self.dtype, local_files_only=True,
                                                      **absent)
        except Exception as e:
            raise ModelError(f"{model_dir}: cannot load a Flux2KleinPipeline: {type(e).__name__}: {e}") from None
        pipe.set_progress_bar_config(disable=True)
        self.pipe = pipe.to(self.device)
        self.steps = steps
        self.guidance = guidance
        self.keep_text_encoder = keep_text_encoder
        self.fixed_embeds = None  # from --prompt-embeds: used whatever the request's prompt
        self.encoded_prompt = None  # the prompt whose embeddings self.embeds holds
        self.embeds = None
        if prompt_embeds is not None:
            from safetensors.torch import load_file

            try:
                tensors = load_file(prompt_embeds)
            except Exception as e:
                raise ModelError(f"{prompt_embeds}: cannot read the prompt embeddings: {e}") from None
            if PROMPT_EMBEDS_KEY not in tensors:
                raise ModelError(f"{prompt_embeds}: has no tensor '{PROMPT_EMBEDS_KEY}'")
            embeds = tensors[PROMPT_EMBEDS_KEY]
            if embeds.ndim == 2:
                embeds = embeds[None]
            self.fixed_embeds = embeds.to(self.device, self.dtype)
            self._free_text_encoder()

    def generation_size(self, width, height):
        """The size the pipeline generates for a request of width x height: the same aspect, at most
        FLUX_MAX_PIXELS, each side at least FLUX_MIN_SIDE_PX and a multiple of the VAE's factor x 2."""
        multiple = self.pipe.vae_scale_factor * 2
        scale = min(1.0, (FLUX_MAX_PIXELS / float(width * height)) ** 0.5)
        scale = max(scale, FLUX_MIN_SIDE_PX / float(min(width, height)))

        def side(n):
            return max(-(-FLUX_MIN_SIDE_PX // multiple) * multiple, int(round(n * scale)) // multiple * multiple)

        return side(width), side(height)

    def _free_text_encoder(self):
        import gc

        import torch

        if self.pipe.text_encoder is None:
            return
        self.pipe.text_encoder = None
        self.pipe.tokenizer = None
        gc.collect()
        if self.device.type == "cuda":
            torch.cuda.empty_cache()

    def _prompt_embeds(self, prompt):
        """The prompt's embeddings: computed once, then the text encoder is freed (a 4B text encoder is as large
        as the transformer); a later request with another prompt is refused unless --keep-text-encoder."""
        import torch

        if self.fixed_embeds is not None:
            return self.fixed_embeds
        if self.encoded_prompt is not None and prompt == self.encoded_prompt:
            return self.embeds
        if self.pipe.text_encoder is None:
            raise RequestError("this worker encoded another prompt and freed its text encoder; run it with "
                               "--keep-text-encoder to change prompts")
        with torch.no_grad():
            embeds, _ = self.pipe.encode_prompt(prompt=prompt, device=self.device)
        self.embeds, self.encoded_prompt = embeds, prompt
        if not self.keep_text_encoder:
            self._free_text_encoder()
            print("satsplat_worker: the prompt is encoded; the text encoder is freed", file=sys.stderr, flush=True)
        return embeds

    def answer(self, request):
        import torch
        from PIL import Image

        _require_size(request)
        rgb, _ = files.read_input(request["input"])  # holes are black: the prompt asks for black no-data
        width, height = request["width"], request["height"]
        gen_w, gen_h = self.generation_size(width, height)
        # The render, in the generated frame, is the conditioning image.
        condition = np.clip(_resize(rgb, gen_w, gen_h), 0.0, 1.0)
        condition = Image.fromarray(np.round(condition * 255.0).astype(np.uint8), mode="RGB")
        generator = torch.Generator(device="cpu").manual_seed(int(request["seed"]))
        embeds = self._prompt_embeds(request["prompt"])
        with torch.no_grad():
            out = self.pipe(image=condition, prompt_embeds=embeds, height=gen_h, width=gen_w,
                            num_inference_steps=self.steps, guidance_scale=self.guidance, generator=generator,
                            output_type="np").images
        refined = np.asarray(out[0], dtype=np.float32)
        refined = np.clip(_resize(refined, width, height), 0.0, 1.0)
        files.write_tiff(request["output"], refined)
        return None


class DepthAnythingBackend:
    """``depth`` with transformers' AutoModelForDepthEstimation (Depth Anything V2). Its relative models
    (config depth_estimation_type "relative", the default) predict affine-invariant inverse depth: the reply's
    depth_kind is "disparity" (larger = nearer). Its metric models predict depth in metres: "depth"."""

    name = "depth-anything-v2"
    capabilities = ("depth",)

    def __init__(self, model_dir, device=None):
        _check_folder(model_dir, "config.json")
        _check_model_type(model_dir, ("depth_anything",), "a Depth Anything model")
        from transformers import AutoImageProcessor, AutoModelForDepthEstimation

        self.device = _torch_device(device)
        self.processor, self.model = _load_processor_and_model(
            model_dir, AutoImageProcessor, AutoModelForDepthEstimation, "a depth model", self.device)
        kind = getattr(self.model.config, "depth_estimation_type", "relative") or "relative"
        self.depth_kind = "depth" if kind == "metric" else "disparity"

    def answer(self, request):
        import torch

        _require_size(request)
        rgb, _ = files.read_input(request["input"])
        inputs = self.processor(images=rgb, return_tensors="pt", do_rescale=False)
        with torch.no_grad():
            pred = self.model(pixel_values=inputs["pixel_values"].to(self.device)).predicted_depth
        pred = pred.float().cpu().numpy().reshape(pred.shape[-2], pred.shape[-1], 1)
        depth = _resize(pred, request["width"], request["height"])[:, :, 0]
        if not np.isfinite(depth).all():
            raise RequestError("the model predicted non-finite depth")
        files.write_tiff(request["output"], depth)
        return self.depth_kind


class ClipBackend:
    """``embed`` with transformers' CLIPVisionModelWithProjection: the projected image features (image_embeds,
    not normalised; FID-CLIP uses them as they are, CMMD normalises them)."""

    name = "clip"
    capabilities = ("embed",)

    def __init__(self, model_dir, device=None):
        _check_folder(model_dir, "config.json")
        _check_model_type(model_dir, ("clip", "clip_vision_model"), "a CLIP model")
        from transformers import CLIPImageProcessor, CLIPVisionModelWithProjection

        self.device = _torch_device(device)
        self.processor, self.model = _load_processor_and_model(
            model_dir, CLIPImageProcessor, CLIPVisionModelWithProjection, "a CLIP vision model", self.device)

    def answer(self, request):
        import torch

        rgb, _ = files.read_input(request["input"])
        inputs = self.processor(images=rgb, return_tensors="pt", do_rescale=False)
        with torch.no_grad():
            feats = self.model(pixel_values=inputs["pixel_values"].to(self.device)).image_embeds
        files.write_npy(request["output"], feats.float().cpu().numpy().reshape(-1))
        return None


BACKENDS = {
    Flux2KleinBackend.name: Flux2KleinBackend,
    DepthAnythingBackend.name: DepthAnythingBackend,
    ClipBackend.name: ClipBackend,
}
