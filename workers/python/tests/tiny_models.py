"""Tiny random-weight models of the Python worker's backends, as the diffusers and transformers test suites
build theirs: tiny configs, save_pretrained to a folder; no download. The pytest fixtures (conftest.py) and the
C++ test of the client against the Python worker (tests/worker/python_worker_test.cc) use them:

    python tiny_models.py OUT_DIR   # writes OUT_DIR/{flux2-klein,flux2-klein-no-text-encoder,depth-anything-v2,clip}
"""

import os
import sys

# The tiny FLUX.2 [klein]'s text encoder: a Qwen3 of this width; the pipeline stacks the hidden states of its
# layers 9, 18 and 27 (so it has 28 layers), and the transformer reads 3 x this width.
TINY_TEXT_HIDDEN = 16
TINY_TEXT_LAYERS = 28
TINY_TEXT_DIM = 3 * TINY_TEXT_HIDDEN
# The number of tokens of the prompt embeddings the tests may pass instead of the text encoder.
TINY_PROMPT_TOKENS = 7
# The tiny CLIP's projection size: the embed output's length.
TINY_CLIP_DIM = 12
# Special tokens of the tiny Qwen tokenizer (the pipeline's chat template uses the last two).
TINY_SPECIAL_TOKENS = ("<|endoftext|>", "<|im_start|>", "<|im_end|>")
TINY_CHAT_TEMPLATE = ("{% for m in messages %}<|im_start|>{{ m['role'] }}\n{{ m['content'] }}<|im_end|>\n"
                      "{% endfor %}{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}")


def build_tokenizer():
    """A byte-level BPE tokenizer with no merges (one token per byte) in Qwen2TokenizerFast's form."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers
    from transformers import Qwen2TokenizerFast

    vocab = {c: i for i, c in enumerate(sorted(pre_tokenizers.ByteLevel.alphabet()))}
    for t in TINY_SPECIAL_TOKENS:
        vocab[t] = len(vocab)
    tok = Tokenizer(models.BPE(vocab=vocab, merges=[]))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    tok.add_special_tokens(list(TINY_SPECIAL_TOKENS))
    return Qwen2TokenizerFast(tokenizer_object=tok, eos_token="<|im_end|>", pad_token="<|endoftext|>",
                              chat_template=TINY_CHAT_TEMPLATE), len(vocab)


def build_flux(folder, without_text_encoder=None):
    """A FLUX.2 [klein] pipeline with its text encoder and tokenizer at folder; when without_text_encoder is
    a path, the same pipeline without them there, and prompt embeddings for it (the returned file)."""
    import torch
    from diffusers import (AutoencoderKLFlux2, FlowMatchEulerDiscreteScheduler, Flux2KleinPipeline,
                           Flux2Transformer2DModel)
    from safetensors.torch import save_file
    from transformers import Qwen3Config, Qwen3ForCausalLM

    torch.manual_seed(0)
    # 4 VAE blocks: a scale factor of 8 as the real model; 4 latent channels, patchified 2 x 2 to 16.
    vae = AutoencoderKLFlux2(block_out_channels=(8, 8, 8, 8), layers_per_block=1, latent_channels=4,
                             norm_num_groups=4, sample_size=64)
    transformer = Flux2Transformer2DModel(patch_size=1, in_channels=16, num_layers=1, num_single_layers=1,
                                          attention_head_dim=16, num_attention_heads=2,
                                          joint_attention_dim=TINY_TEXT_DIM, timestep_guidance_channels=32,
                                          axes_dims_rope=(4, 4, 4, 4), guidance_embeds=False)
    tokenizer, vocab_size = build_tokenizer()
    text_encoder = Qwen3ForCausalLM(Qwen3Config(vocab_size=vocab_size, hidden_size=TINY_TEXT_HIDDEN,
                                                intermediate_size=2 * TINY_TEXT_HIDDEN,
                                                num_hidden_layers=TINY_TEXT_LAYERS, num_attention_heads=2,
                                                num_key_value_heads=1, head_dim=TINY_TEXT_HIDDEN // 2,
                                                max_position_embeddings=1024))
    scheduler = FlowMatchEulerDiscreteScheduler()
    Flux2KleinPipeline(scheduler=scheduler, vae=vae, text_encoder=text_encoder, tokenizer=tokenizer,
                       transformer=transformer, is_distilled=True).save_pretrained(folder)
    if without_text_encoder is None:
        return None
    Flux2KleinPipeline(scheduler=scheduler, vae=vae, text_encoder=None, tokenizer=None, transformer=transformer,
                       is_distilled=True).save_pretrained(without_text_encoder)
    embeds = os.path.join(without_text_encoder, "prompt_embeds.safetensors")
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



def build_all(root):
    """Builds the three models under root; returns their folders and the prompt embeddings' file."""
    names = ("flux2-klein", "flux2-klein-no-text-encoder", "depth-anything-v2", "clip")
    flux, flux_no_te, depth, clip = (os.path.join(root, n) for n in names)
    embeds = build_flux(flux, flux_no_te)
    build_depth(depth)
    build_clip(clip)
    return {"flux2-klein": flux, "flux2-klein-no-text-encoder": flux_no_te, "prompt_embeds": embeds,
            "depth-anything-v2": depth, "clip": clip}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tiny_models.py OUT_DIR")
    build_all(sys.argv[1])
