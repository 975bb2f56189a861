"""The files of the worker protocol (docs/formats.md, "The worker protocol", "Files").

Inputs: a Float32 TIFF of 3 bands (RGB in [0, 1]) or 4 bands (RGB and alpha); a pixel not finite in some band,
or whose alpha is below HOLE_ALPHA, is a hole the render did not cover. Outputs are written atomically: a
temporary name in the output's folder, then a rename.
"""

import os
import tempfile

import numpy as np
import tifffile

from .protocol import RequestError

# An input pixel with alpha below this is a hole (src/worker/files.h, kHoleAlpha).
HOLE_ALPHA = 0.5


def read_input(path):
    """Returns (rgb, holes): rgb float32 (H, W, 3) in [0, 1] with holes set to 0, holes bool (H, W)."""
    try:
        data = tifffile.imread(path)
    except FileNotFoundError:
        raise RequestError(f"{path}: does not exist") from None
    except Exception as e:
        raise RequestError(f"{path}: is not a readable TIFF ({e})") from None
    data = np.asarray(data, dtype=np.float32)
    if data.ndim == 3 and data.shape[0] in (3, 4) and data.shape[2] not in (3, 4):
        data = np.moveaxis(data, 0, -1)  # planar (band-interleaved) layout
    if data.ndim != 3 or data.shape[2] not in (3, 4):
        raise RequestError(f"{path}: has shape {data.shape}, expected 3 or 4 bands")
    holes = ~np.isfinite(data).all(axis=2)
    if data.shape[2] == 4:
        holes |= ~(np.nan_to_num(data[:, :, 3], nan=0.0) >= HOLE_ALPHA)
    rgb = np.clip(np.nan_to_num(data[:, :, :3], nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0)
    rgb[holes] = 0.0
    return rgb, holes


def _atomic(path, write):
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix="-" + os.path.basename(path), dir=folder)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_tiff(path, image):
    """Writes a float32 (H, W) or (H, W, 3) image as an uncompressed TIFF, atomically."""
    image = np.ascontiguousarray(image, dtype=np.float32)
    if not np.isfinite(image).all():
        raise RequestError(f"{path}: the output has non-finite values")
    if image.ndim == 3:
        if image.shape[2] != 3:
            raise RequestError(f"{path}: the output has {image.shape[2]} bands, expected 3")
        photometric = "rgb"
    elif image.ndim == 2:
        photometric = "minisblack"
    else:
        raise RequestError(f"{path}: the output has shape {image.shape}")
    _atomic(path, lambda tmp: tifffile.imwrite(tmp, image, photometric=photometric, planarconfig="contig"))


def write_npy(path, vector):
    """Writes a float32 vector of shape (D,) as .npy (format 1.0), atomically."""
    vector = np.ascontiguousarray(np.asarray(vector, dtype="<f4").reshape(-1))
    if vector.size == 0 or not np.isfinite(vector).all():
        raise RequestError(f"{path}: the embedding is empty or not finite")

    def write(tmp):
        with open(tmp, "wb") as f:
            np.lib.format.write_array(f, vector, version=(1, 0), allow_pickle=False)

    _atomic(path, write)
