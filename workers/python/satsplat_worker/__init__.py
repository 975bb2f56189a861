"""satsplat's reference model worker: ``python -m satsplat_worker --backend NAME --model DIR``.

Speaks the satsplat worker protocol, version 1 (docs/formats.md, "The worker protocol") on stdin and stdout,
with the model backends of backends.py. Offline only: models load from local folders.
"""
