"""python -m satsplat_worker --backend flux2-klein|depth-anything-v2|clip --model DIR [--device cpu|cuda:N]"""

import argparse
import os
import sys

# Exit status of a worker that cannot start (bad arguments, a model folder that is missing or not a model):
# satsplat reports it with the last line of the worker's stderr.
EXIT_CANNOT_START = 2


def _offline():
    """No hub access at run time: every model comes from its local folder."""
    for key in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE", "HF_DATASETS_OFFLINE", "DIFFUSERS_OFFLINE"):
        os.environ[key] = "1"
    os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
    os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")


def _protocol_stdout():
    """Returns a text stream on the process's real stdout for the protocol lines, and points fd 1 (and
    sys.stdout) at stderr, so that whatever the libraries print, in Python or in C, goes to the log."""
    out = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    return out


def parse_args(argv):
    p = argparse.ArgumentParser(prog="python -m satsplat_worker", description=__doc__)
    p.add_argument("--backend", required=True, choices=["flux2-klein", "depth-anything-v2", "clip"])
    p.add_argument("--model", required=True, help="the model's local folder (save_pretrained layout)")
    p.add_argument("--device", default=None, help="cpu or cuda:N (default: cuda:0 when CUDA is available)")
    p.add_argument("--steps", type=int, default=None, help="flux2-klein: denoising steps (default 4)")
    p.add_argument("--guidance", type=float, default=None, help="flux2-klein: guidance scale (default 1)")
    p.add_argument("--prompt-embeds", default=None,
                   help="flux2-klein: a safetensors file whose 'prompt_embeds' tensor is used for every "
                        "request instead of encoding the request's prompt (a model folder without text encoder)")
    p.add_argument("--keep-text-encoder", action="store_true",
                   help="flux2-klein: keep the text encoder after the first prompt (requests change prompts)")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    _offline()
    out = _protocol_stdout()
    from . import backends, protocol

    name = "satsplat_worker"
    try:
        cls = backends.BACKENDS[args.backend]
        if args.backend == "flux2-klein":
            kwargs = {"prompt_embeds": args.prompt_embeds, "keep_text_encoder": args.keep_text_encoder}
            if args.steps is not None:
                if args.steps < 1:
                    raise backends.ModelError(f"--steps {args.steps}: must be at least 1")
                kwargs["steps"] = args.steps
            if args.guidance is not None:
                kwargs["guidance"] = args.guidance
            backend = cls(args.model, device=args.device, **kwargs)
        else:
            for flag, value in (("--steps", args.steps), ("--guidance", args.guidance),
                                ("--prompt-embeds", args.prompt_embeds)):
                if value is not None:
                    raise backends.ModelError(f"{flag} is an option of backend flux2-klein only")
            backend = cls(args.model, device=args.device)
    except backends.ModelError as e:
        print(f"{name}: {e}", file=sys.stderr, flush=True)
        return EXIT_CANNOT_START
    print(f"{name}: backend {backend.name} loaded from {args.model} on {backend.device}", file=sys.stderr,
          flush=True)
    return protocol.serve(backend, sys.stdin, out)


if __name__ == "__main__":
    sys.exit(main())
