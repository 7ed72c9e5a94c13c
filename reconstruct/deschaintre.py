"""Reader (and writer, for tests) of the 2018 Deschaintre et al. dataset layout.

One PNG per material: a strip of five square tiles side by side, in the order input photo,
normal, diffuse, roughness, specular (288 x 1440 for training, 256 x 1280 for testing), all
8- or 16-bit. The maps use the encodings of CONVENTIONS section 2 (``reconstruct.encoding``):
normal ``n * 0.5 + 0.5``, diffuse and specular sRGB, roughness linear and stored as grey RGB.
The photo is sRGB and is decoded to linear. Normals are read as stored, i.e. as "+y up" maps
like ours (our reading of the dataset's renderer, which puts the image's top row at ``+y``; not
checked against the released data here), so no flip is applied.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np
import torch

from svbrdf_base.errors import InputError

from .encoding import ROUGHNESS, SVBRDF_CHANNELS, decode_svbrdf, encode_svbrdf, linear_to_srgb, srgb_to_linear

TILES = 5  # photo, normal, diffuse, roughness, specular
TRAIN_TILE_SIZE = 288
TEST_TILE_SIZE = 256


def _read_rgb(path: Path) -> np.ndarray:
    """An image file as float32 RGB ``[H, W, 3]`` in [0, 1] (8 or 16 bit)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{path}: cannot read image (missing, not an image or corrupt)")
    if img.dtype == np.uint8 or img.dtype == np.uint16:
        scale = float(np.iinfo(img.dtype).max)
    else:
        raise InputError(f"{path}: unsupported pixel type {img.dtype} (expected 8- or 16-bit)")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    elif img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    else:
        raise InputError(f"{path}: unsupported channel count {img.shape[2]} (expected 1, 3 or 4)")
    return img.astype(np.float32) / np.float32(scale)


def load_strip(path: str | os.PathLike) -> tuple[torch.Tensor, torch.Tensor]:
    """Read one dataset strip.

    Returns ``(photo, svbrdf)``: the photo ``[3, S, S]`` decoded from sRGB to linear, and the
    decoded SVBRDF ``[10, S, S]`` (unit normals, linear albedos, roughness the mean of the grey
    tile's channels), both float32. Raises :class:`svbrdf_base.errors.InputError` for an
    unreadable file or one whose width is not five times its height.
    """
    path = Path(path)
    img = _read_rgb(path)
    height, width = img.shape[:2]
    if height == 0 or width != TILES * height:
        raise InputError(
            f"{path}: expected a strip of {TILES} square tiles (width = {TILES} x height), "
            f"got {width} x {height}"
        )
    chw = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))
    tiles = [chw[:, :, k * height:(k + 1) * height] for k in range(TILES)]
    photo = srgb_to_linear(tiles[0]).contiguous()
    rough = tiles[3].mean(dim=0, keepdim=True)
    encoded = torch.cat([tiles[1], tiles[2], rough, tiles[4]], dim=0)
    svbrdf = decode_svbrdf(encoded).contiguous()  # integer pixels: always finite
    return photo, svbrdf


def write_strip(path: str | os.PathLike, photo: torch.Tensor, svbrdf: torch.Tensor) -> None:
    """Write ``photo`` (linear ``[3, S, S]``) and ``svbrdf`` (``[10, S, S]``) as an 8-bit strip
    (photo and albedos sRGB-encoded, normal ``n*0.5+0.5``, roughness grey), atomically."""
    photo = torch.as_tensor(photo, dtype=torch.float32).detach().cpu()
    svbrdf = torch.as_tensor(svbrdf, dtype=torch.float32).detach().cpu()
    if photo.ndim != 3 or photo.shape[0] != 3 or photo.shape[1] != photo.shape[2]:
        raise ValueError(f"photo: expected [3, S, S], got shape {tuple(photo.shape)}")
    if svbrdf.ndim != 3 or svbrdf.shape[0] != SVBRDF_CHANNELS or svbrdf.shape[1:] != photo.shape[1:]:
        raise ValueError(
            f"svbrdf: expected [{SVBRDF_CHANNELS}, S, S] matching the photo, got {tuple(svbrdf.shape)}"
        )
    enc = encode_svbrdf(svbrdf)
    tiles = [linear_to_srgb(photo), enc[0:3], enc[3:6], enc[ROUGHNESS].expand(3, -1, -1), enc[7:10]]
    strip = torch.cat(tiles, dim=2).permute(1, 2, 0).numpy()
    pixels = np.clip(np.rint(strip * 255.0), 0, 255).astype(np.uint8)
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        if not cv2.imwrite(tmp, cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)):
            raise OSError(f"{path}: could not write PNG")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


class DeschaintreDataset(torch.utils.data.Dataset):
    """The strips of ``folder`` (``*.png``, sorted by name) as ``(photo, svbrdf)`` pairs.

    Tiles larger than ``crop`` are cropped to ``crop x crop``: at a random position when
    ``train`` (deterministic in ``seed`` and the index), centred otherwise; tiles of exactly
    ``crop`` (the 256 test strips) are returned whole. A tile smaller than ``crop`` raises
    :class:`svbrdf_base.errors.InputError`.
    """

    def __init__(self, folder: str | os.PathLike, crop: int = 256, train: bool = True, seed: int = 0) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(f"{self.folder}: not a folder")
        self.files = sorted(p for p in self.folder.iterdir() if p.suffix.lower() == ".png" and p.is_file())
        if not self.files:
            raise InputError(f"{self.folder}: no .png strips found")
        if crop <= 0:
            raise ValueError(f"crop must be positive, got {crop}")
        self.crop = int(crop)
        self.train = bool(train)
        self.seed = int(seed)

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        index = int(index)
        if index < 0:
            index += len(self.files)
        path = self.files[index]
        photo, svbrdf = load_strip(path)
        size = photo.shape[-1]
        if size < self.crop:
            raise InputError(f"{path}: tiles are {size} x {size}, smaller than the crop {self.crop}")
        if size == self.crop:
            return photo, svbrdf
        if self.train:
            rng = np.random.default_rng([self.seed, int(index)])
            top, left = (int(v) for v in rng.integers(0, size - self.crop + 1, 2))
        else:
            top = left = (size - self.crop) // 2
        window = (slice(None), slice(top, top + self.crop), slice(left, left + self.crop))
        return photo[window].contiguous(), svbrdf[window].contiguous()
