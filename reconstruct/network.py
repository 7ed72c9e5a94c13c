"""SVBRDF reconstruction network (NAFNet, Chen et al. 2022) and the conditional patch critic.

The paper (section 3.3) uses the image-restoration architecture of Chen et al. 2022,
"Simple Baselines for Image Restoration" (NAFNet), as an image-to-SVBRDF translator, and
a patch critic in the style of Vecchio et al. 2021 (SurfaceNet) for the conditional
Wasserstein loss of Eq. 7. The losses themselves live in :mod:`reconstruct.losses`.

Input transform
    The network is fed the linear radiance image exactly as :func:`ltcrender.render`
    returns it. Inside the model it becomes ``log1p(input_scale * max(image, 0))``
    (:func:`transform_input`). A fixed transform, rather than dividing each image by its
    mean, because the capture uses one known pattern and intensity (the model records
    the setup it was trained for), so the absolute radiance level carries the albedo's
    magnitude: per-image normalisation would make a uniformly darker material look the
    same as a brighter one (the paper's Fig. 5 shows albedo error following intensity
    bias, i.e. the network does read absolute levels). The logarithm compresses the
    mirror highlight of the screen, which can be orders of magnitude above the diffuse
    level, and ``log1p`` stays linear (slope ``input_scale``) near zero, maps 0 to 0 and
    is finite everywhere on ``[0, inf)``. With the default geometry (CONVENTIONS s.1)
    diffuse radiance is roughly ``k_d / pi`` times an irradiance below 1, i.e. mostly
    under 0.1, and highlights reach about ``k_s`` (up to 1): ``input_scale = 10`` puts the
    bend of the curve between the two.

Output mapping (CONVENTIONS s.2 channel layout, :mod:`reconstruct.encoding`)
    The last convolution gives 10 raw channels. Normal: raw channels 0 and 1 are the surface's
    slopes, ``n = normalize(raw_x, raw_y, 1)``, so ``z > 0`` always, a zero raw output is the
    flat normal ``(0, 0, 1)`` and ``dn_xy / d raw_xy`` is the identity there. Raw channel 2 is
    not used (kept so the last convolution keeps the map's 10-channel layout): a free ``z``, as
    in ``normalize(raw_x, raw_y, softplus(raw_z))``, lets the L1 loss flatten every normal by
    growing ``z``, which divides the slopes' gradient by ``z``; the first shipped run sat there
    for 3000 steps (raw ``z`` about 32, predicted normals flat to 2e-3). Diffuse, roughness and
    specular: sigmoid into ``[0, 1]`` (linear albedos, perceptual roughness).

    ``normal_output = "height"`` (off by default) makes raw channel 0 a height field ``h`` in
    pixel pitches and the normal ``normalize(-dh/dx, -dh/dy, 1)`` from its finite differences
    (:func:`height_to_normal`; x grows with the column, y falls with the row, CONVENTIONS s.2).
    Such normals are integrable by construction: a per-pixel tilt the image cannot pin down can
    no longer be chosen freely at each pixel. Pixel pitches rather than sample widths, so that
    the same features give the same slopes at any resolution, as a convolution sees them.

Options (all off by default: the shipped model's configuration is unchanged)
    ``upsample_init = "icnr"``: the 1x1 convolution before each PixelShuffle starts as ICNR
    (Aitken et al. 2017), every one of the four sub-pixel filters a copy of one filter, so a
    fresh upsampler is nearest-neighbour upsampling of a 1x1 convolution: no checkerboard at
    the stride at initialisation.
    ``global_track = true``: a per-image global feature vector in the manner of Deschaintre et
    al. 2018. The mean over the pixels of every encoder level's and the middle block's features
    goes through two fully connected layers; a linear map of that vector is added, broadcast
    over the pixels, to the decoder's input at each scale. Its output layers start at zero, so
    a fresh network computes what one without the track computes. NAFNet's channel attention
    is global too, but per block and multiplicative; this carries context (metal or dielectric,
    the material's overall tone) from the whole image to every scale additively.
    ``attention_window = N`` (the training crop's size, set by the trainer's ``crop``): every
    block's channel attention pools over an ``N x N`` box around each pixel (at level ``k``,
    ``N / 2^k`` of its pixels) instead of over the whole frame, wherever the frame is larger (TLC,
    Chu et al. 2022). A network trained on ``N x N`` crops of larger renders saw the statistics
    of such a box; on a whole sample at test, global pooling would feed it different ones. On a
    frame of at most ``N`` a side it computes exactly what the global pooling computes. (The
    global track, if on, still pools over the whole frame: it is meant to see it.)

Sizes
    ``H`` and ``W`` need not be multiples of ``2**levels``: the input is padded
    (replicate) to the next multiple and the output cropped back.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from reconstruct.encoding import DIFFUSE, NORMAL, ROUGHNESS, SPECULAR, SVBRDF_CHANNELS

IMAGE_CHANNELS = 3
POSITION_CHANNELS = 2
DEFAULT_INPUT_SCALE = 10.0

# Sized for training on a 2-core CPU (1,138,506 parameters). The NAFNet paper's
# deblurring model is width 32/64, enc_blocks [1, 1, 1, 28], middle 1, dec_blocks [1, 1, 1, 1].
DEFAULT_NET_CONFIG = {
    "width": 16,
    "enc_blocks": [1, 1, 1, 1],
    "middle_blocks": 1,
    "dec_blocks": [1, 1, 1, 1],
    "position_channels": True,
    "input_scale": DEFAULT_INPUT_SCALE,
    "dw_expand": 2,
    "ffn_expand": 2,
    "normal_output": "slopes",
    "upsample_init": "default",
    "global_track": False,
    "attention_window": 0,
}
NORMAL_OUTPUTS = ("slopes", "height")
UPSAMPLE_INITS = ("default", "icnr")
# Width of the global track's feature vector, in multiples of the network's width.
GLOBAL_TRACK_EXPANSION = 4


def transform_input(image: torch.Tensor, input_scale: float = DEFAULT_INPUT_SCALE) -> torch.Tensor:
    """The model-side transform of a linear radiance image: ``log1p(input_scale * max(image, 0))``."""
    return torch.log1p(image.clamp_min(0.0) * input_scale)


def position_grid(height: int, width: int, *, device=None, dtype=torch.float32) -> torch.Tensor:
    """Normalised pixel-centre coordinates ``[2, H, W]`` in ``(-1, 1)``: channel 0 is x, channel 1 is y.

    Follows CONVENTIONS s.2: column 0 is the sample's ``-x`` edge and row 0 its ``+y`` edge,
    so ``x = 2 (j + 0.5) / W - 1`` and ``y = 1 - 2 (i + 0.5) / H`` (the world point divided by s/2).
    """
    x = (torch.arange(width, device=device, dtype=dtype) + 0.5) * (2.0 / width) - 1.0
    y = 1.0 - (torch.arange(height, device=device, dtype=dtype) + 0.5) * (2.0 / height)
    return torch.stack([x.expand(height, width), y[:, None].expand(height, width)])


class LayerNorm2d(nn.Module):
    """Layer norm over the channel axis of a ``[B, C, H, W]`` tensor, with per-channel affine.

    Not ``GroupNorm(1, C)``: that normalises over ``C, H, W`` together, a different function."""

    def __init__(self, channels: int, eps: float = 1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(channels))
        self.bias = nn.Parameter(torch.zeros(channels))
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # F.layer_norm over a channels-last view: same result as normalising over dim 1 by
        # hand, and several times faster on CPU (forward + backward); on a channels-last
        # tensor the view is contiguous and nothing is copied.
        y = F.layer_norm(x.permute(0, 2, 3, 1), (x.shape[1],), self.weight, self.bias, self.eps)
        return y.permute(0, 3, 1, 2)


def local_mean(x: torch.Tensor, window: int) -> torch.Tensor:
    """``[B, C, H, W]`` -> the same shape: each pixel's mean over the ``window x window`` box around
    it (clipped to the frame's size), the boxes of pixels nearer an edge than half a window held at
    the edge (TLC, Chu et al. 2022: at test the statistics a training crop of that size saw). Box
    sums from cumulative sums, so the cost does not grow with the window."""
    h, w = x.shape[-2:]
    kh, kw = min(window, h), min(window, w)
    c = F.pad(x.cumsum(-2).cumsum(-1), (1, 0, 1, 0))
    box = c[..., kh:, kw:] - c[..., :-kh, kw:] - c[..., kh:, :-kw] + c[..., :-kh, :-kw]
    top, left = (kh - 1) // 2, (kw - 1) // 2
    box = F.pad(box, (left, kw - 1 - left, top, kh - 1 - top), mode="replicate")
    return box / (kh * kw)


class SimpleGate(nn.Module):
    """Split the channels in two halves and multiply them (NAFNet's replacement for GELU)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x1, x2 = x.chunk(2, dim=1)
        return x1 * x2


class NAFBlock(nn.Module):
    """NAFNet's nonlinear-activation-free block.

    ``y = x + beta * conv(SCA(SG(dwconv(conv(LN(x))))))``, then
    ``out = y + gamma * conv(SG(conv(LN(y))))``. ``beta`` and ``gamma`` start at zero, so a
    freshly built block is the identity.
    """

    def __init__(self, c: int, dw_expand: int = 2, ffn_expand: int = 2):
        super().__init__()
        dw_channel = c * dw_expand
        self.conv1 = nn.Conv2d(c, dw_channel, 1)
        self.conv2 = nn.Conv2d(dw_channel, dw_channel, 3, padding=1, groups=dw_channel)
        self.conv3 = nn.Conv2d(dw_channel // 2, c, 1)
        # Simplified channel attention: global average pool, 1x1 conv, multiply.
        self.sca = nn.Sequential(nn.AdaptiveAvgPool2d(1), nn.Conv2d(dw_channel // 2, dw_channel // 2, 1))
        self.sg = SimpleGate()
        ffn_channel = c * ffn_expand
        self.conv4 = nn.Conv2d(c, ffn_channel, 1)
        self.conv5 = nn.Conv2d(ffn_channel // 2, c, 1)
        self.norm1 = LayerNorm2d(c)
        self.norm2 = LayerNorm2d(c)
        self.beta = nn.Parameter(torch.zeros(1, c, 1, 1))
        self.gamma = nn.Parameter(torch.zeros(1, c, 1, 1))
        self.pool_window = 0  # > 0: the attention pools over boxes this wide (:func:`local_mean`)

    def attention(self, x: torch.Tensor) -> torch.Tensor:
        """The channel attention's weights: from the global mean, or from the local mean over
        ``pool_window`` where the frame is larger than that (on a frame no larger, the same)."""
        if self.pool_window and max(x.shape[-2:]) > self.pool_window:
            return self.sca[1](local_mean(x, self.pool_window))
        return self.sca(x)

    def forward(self, inp: torch.Tensor) -> torch.Tensor:
        x = self.conv2(self.conv1(self.norm1(inp)))
        x = self.sg(x)
        x = self.conv3(x * self.attention(x))
        y = inp + x * self.beta
        x = self.conv5(self.sg(self.conv4(self.norm2(y))))
        return y + x * self.gamma


def _blocks(n: int, c: int, dw_expand: int, ffn_expand: int) -> nn.Sequential:
    return nn.Sequential(*[NAFBlock(c, dw_expand, ffn_expand) for _ in range(n)])


class SVBRDFNet(nn.Module):
    """NAFNet U-Net mapping a linear radiance image ``[B, 3, H, W]`` to an SVBRDF ``[B, 10, H, W]``.

    ``width`` channels at full resolution, doubled at each of ``len(enc_blocks)`` levels
    (stride-2 2x2 conv down, 1x1 conv + PixelShuffle up, skip additions). With
    ``position_channels`` the normalised x, y coordinate maps of :func:`position_grid` are
    appended to the transformed image, so the network knows where in the frame (and so
    where relative to the screen's mirror highlight) each pixel lies.
    """

    def __init__(
        self,
        width: int = 16,
        enc_blocks: list[int] | tuple[int, ...] = (1, 1, 1, 1),
        middle_blocks: int = 1,
        dec_blocks: list[int] | tuple[int, ...] = (1, 1, 1, 1),
        position_channels: bool = True,
        input_scale: float = DEFAULT_INPUT_SCALE,
        dw_expand: int = 2,
        ffn_expand: int = 2,
        normal_output: str = "slopes",
        upsample_init: str = "default",
        global_track: bool = False,
        attention_window: int = 0,
    ):
        super().__init__()
        enc_blocks = [int(n) for n in enc_blocks]
        dec_blocks = [int(n) for n in dec_blocks]
        if len(enc_blocks) != len(dec_blocks):
            raise ValueError(f"enc_blocks {enc_blocks} and dec_blocks {dec_blocks} must have the same length")
        if width < 1 or min(enc_blocks + dec_blocks + [middle_blocks], default=0) < 0:
            raise ValueError("width must be positive and block counts non-negative")
        if input_scale <= 0:
            raise ValueError(f"input_scale must be positive, got {input_scale}")
        if normal_output not in NORMAL_OUTPUTS:
            raise ValueError(f"normal_output must be one of {', '.join(NORMAL_OUTPUTS)}, got {normal_output!r}")
        if upsample_init not in UPSAMPLE_INITS:
            raise ValueError(f"upsample_init must be one of {', '.join(UPSAMPLE_INITS)}, got {upsample_init!r}")
        if not isinstance(global_track, bool):
            raise ValueError(f"global_track must be true or false, got {global_track!r}")
        if isinstance(attention_window, bool) or not isinstance(attention_window, int) or attention_window < 0:
            raise ValueError(f"attention_window must be an integer >= 0, got {attention_window!r}")
        self._config = {
            "width": int(width),
            "enc_blocks": enc_blocks,
            "middle_blocks": int(middle_blocks),
            "dec_blocks": dec_blocks,
            "position_channels": bool(position_channels),
            "input_scale": float(input_scale),
            "dw_expand": int(dw_expand),
            "ffn_expand": int(ffn_expand),
            "normal_output": normal_output,
            "upsample_init": upsample_init,
            "global_track": global_track,
            "attention_window": attention_window,
        }
        self.normal_output = normal_output
        self.position_channels = bool(position_channels)
        self.input_scale = float(input_scale)
        in_channels = IMAGE_CHANNELS + (POSITION_CHANNELS if self.position_channels else 0)

        self.intro = nn.Conv2d(in_channels, width, 3, padding=1)
        self.ending = nn.Conv2d(width, SVBRDF_CHANNELS, 3, padding=1)
        self.encoders = nn.ModuleList()
        self.downs = nn.ModuleList()
        self.ups = nn.ModuleList()
        self.decoders = nn.ModuleList()
        chan = width
        for n in enc_blocks:
            self.encoders.append(_blocks(n, chan, dw_expand, ffn_expand))
            self.downs.append(nn.Conv2d(chan, 2 * chan, 2, stride=2))
            chan *= 2
        self.middle = _blocks(middle_blocks, chan, dw_expand, ffn_expand)
        for n in dec_blocks:
            self.ups.append(nn.Sequential(nn.Conv2d(chan, chan * 2, 1, bias=False), nn.PixelShuffle(2)))
            chan //= 2
            self.decoders.append(_blocks(n, chan, dw_expand, ffn_expand))
        self.pad_multiple = 2 ** len(enc_blocks)
        if upsample_init == "icnr":
            for up in self.ups:
                icnr_(up[0].weight, 2)
        if attention_window:
            # Level k runs at 1 / 2^k of the input's resolution: the same box in input pixels.
            levels = [*range(len(enc_blocks)), len(enc_blocks), *reversed(range(len(dec_blocks)))]
            stages = [*self.encoders, self.middle, *self.decoders]
            for level, stage in zip(levels, stages, strict=True):
                for block in stage:
                    block.pool_window = max(1, attention_window >> level)
        # Built last, so the other weights draw the same initial values with or without it.
        self.global_in = self.global_out = None
        if global_track:
            features = GLOBAL_TRACK_EXPANSION * width
            pooled = sum(width * 2 ** k for k in range(len(enc_blocks) + 1))  # encoders and middle
            self.global_in = nn.Sequential(nn.Linear(pooled, features), nn.GELU(),
                                           nn.Linear(features, features), nn.GELU())
            self.global_out = nn.ModuleList(
                nn.Linear(features, width * 2 ** k) for k in reversed(range(len(dec_blocks))))
            for layer in self.global_out:
                nn.init.zeros_(layer.weight)
                nn.init.zeros_(layer.bias)

    def config(self) -> dict:
        """The constructor arguments as a plain dict (ints, floats, bools, lists): ``SVBRDFNet(**cfg)``."""
        return {k: list(v) if isinstance(v, list) else v for k, v in self._config.items()}

    def count_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def prepare_input(self, image: torch.Tensor, positions: torch.Tensor | None = None) -> torch.Tensor:
        """Transformed image, plus position channels if enabled: ``[B, 3 (+2), H, W]``.

        ``positions`` (``[2, H, W]`` or ``[B, 2, H, W]``) replaces the default
        ``position_grid(H, W)``: a tile of a larger image passes the coordinates of its
        pixels in the whole sample, so the network still knows where each pixel lies
        relative to the screen. Ignored by a network built without position channels.
        """
        if image.dim() != 4 or image.shape[1] != IMAGE_CHANNELS:
            raise ValueError(f"image: expected [B, {IMAGE_CHANNELS}, H, W], got shape {tuple(image.shape)}")
        x = transform_input(image, self.input_scale)
        if self.position_channels:
            b, _, h, w = x.shape
            if positions is None:
                pos = position_grid(h, w, device=x.device, dtype=x.dtype)
            else:
                if positions.dim() not in (3, 4) or tuple(positions.shape[-3:]) != (POSITION_CHANNELS, h, w):
                    raise ValueError(f"positions: expected [{POSITION_CHANNELS}, {h}, {w}] or "
                                     f"[B, {POSITION_CHANNELS}, {h}, {w}], got shape {tuple(positions.shape)}")
                pos = positions.to(device=x.device, dtype=x.dtype)
            x = torch.cat([x, pos.expand(b, -1, -1, -1)], dim=1)
        return x

    def forward(self, image: torch.Tensor, positions: torch.Tensor | None = None) -> torch.Tensor:
        """``image [B, 3, H, W]`` -> SVBRDF ``[B, 10, H, W]``; ``positions`` as for :meth:`prepare_input`."""
        x = self.prepare_input(image, positions)
        h, w = x.shape[-2:]
        m = self.pad_multiple
        pad_h, pad_w = (-h) % m, (-w) % m
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")

        x = self.intro(x)
        skips = []
        for encoder, down in zip(self.encoders, self.downs, strict=True):
            x = encoder(x)
            skips.append(x)
            x = down(x)
        x = self.middle(x)
        if self.global_in is None:
            for decoder, up, skip in zip(self.decoders, self.ups, reversed(skips), strict=True):
                x = decoder(up(x) + skip)
        else:
            # Means over the padded frame: the replicate padding weighs the edge pixels a little more.
            g = self.global_in(torch.cat([f.mean(dim=(2, 3)) for f in (*skips, x)], dim=1))
            for decoder, up, skip, out in zip(self.decoders, self.ups, reversed(skips), self.global_out, strict=True):
                x = decoder(up(x) + skip + out(g)[:, :, None, None])
        raw = self.ending(x)[..., :h, :w]
        return raw_to_svbrdf(raw, self.normal_output)


def icnr_(weight: torch.Tensor, scale: int) -> torch.Tensor:
    """ICNR initialisation (Aitken et al. 2017) of the ``[C * scale^2, C_in, k, k]`` weight of a
    convolution followed by ``PixelShuffle(scale)``: one filter per output channel drawn as
    ``Conv2d`` draws them, copied to its ``scale^2`` sub-pixel positions (PixelShuffle takes
    output channel ``c``'s sub-pixels from input channels ``c * scale^2 ... + scale^2 - 1``)."""
    out_channels = weight.shape[0] // scale ** 2
    sub = torch.empty(out_channels, *weight.shape[1:], dtype=weight.dtype)
    nn.init.kaiming_uniform_(sub, a=5 ** 0.5)  # nn.Conv2d's default, over the same fan-in
    with torch.no_grad():
        weight.copy_(sub.repeat_interleave(scale ** 2, dim=0))
    return weight


def height_to_normal(height: torch.Tensor) -> torch.Tensor:
    """Unit normals ``[B, 3, H, W]`` of a height field ``[B, H, W]`` in pixel pitches:
    ``normalize(-dh/dx, -dh/dy, 1)`` with ``x`` growing with the column and ``y`` falling with the
    row (CONVENTIONS s.2: row 0 is the ``+y`` edge). Differences are central inside and one-sided
    at the edges (``torch.gradient``, as ``numpy.gradient`` in :mod:`reconstruct.procedural`); a
    dimension of one pixel has zero slope along it."""
    zero = torch.zeros_like(height)
    d_row = torch.gradient(height, dim=-2)[0] if height.shape[-2] > 1 else zero
    d_col = torch.gradient(height, dim=-1)[0] if height.shape[-1] > 1 else zero
    normal = torch.stack([-d_col, d_row, torch.ones_like(height)], dim=1)  # dh/dy = -d_row
    return normal / normal.norm(dim=1, keepdim=True)


def raw_to_svbrdf(raw: torch.Tensor, normal_output: str = "slopes") -> torch.Tensor:
    """Map 10 unconstrained channels to a valid SVBRDF (unit normal with z > 0, the rest in [0, 1]).

    ``normal_output="slopes"``: channels 0, 1 are the normal's slopes, channel 2 is ignored;
    ``"height"``: channel 0 is a height field (:func:`height_to_normal`), 1 and 2 are ignored
    (module docstring)."""
    if normal_output == "height":
        normal = height_to_normal(raw[:, 0])
    elif normal_output == "slopes":
        xy = raw[:, NORMAL][:, :2]
        normal = torch.cat([xy, torch.ones_like(xy[:, :1])], dim=1)
        normal = normal / normal.norm(dim=1, keepdim=True)
    else:
        raise ValueError(f"normal_output: expected one of {', '.join(NORMAL_OUTPUTS)}, got {normal_output!r}")
    return torch.cat(
        [
            normal,
            torch.sigmoid(raw[:, DIFFUSE]),
            torch.sigmoid(raw[:, ROUGHNESS]),
            torch.sigmoid(raw[:, SPECULAR]),
        ],
        dim=1,
    )


class PatchCritic(nn.Module):
    """Conditional patch critic for the Wasserstein loss (Eq. 7; Vecchio et al. 2021).

    ``forward(image, encoded_maps) -> [B, 1, h, w]`` patch scores, where ``image`` is the
    linear radiance image (transformed inside by :func:`transform_input`, as the network's
    input) and ``encoded_maps`` the SVBRDF in its stored encoding
    (:func:`reconstruct.encoding.encode_svbrdf`, every channel in [0, 1]); the two are
    concatenated into 13 channels. ``n_layers`` stride-2 4x4 convolutions with LeakyReLU
    (no normalisation layers: batch norm breaks the per-sample gradient penalty), then a
    3x3 conv and a 3x3 conv to one channel, so ``h = H / 2**n_layers`` for sizes that divide.
    The losses in :mod:`reconstruct.losses` take raw SVBRDFs and encode them.
    """

    def __init__(self, base_channels: int = 32, n_layers: int = 3, input_scale: float = DEFAULT_INPUT_SCALE):
        super().__init__()
        if n_layers < 1 or base_channels < 1:
            raise ValueError("n_layers and base_channels must be positive")
        self._config = {
            "base_channels": int(base_channels),
            "n_layers": int(n_layers),
            "input_scale": float(input_scale),
        }
        self.input_scale = float(input_scale)
        layers: list[nn.Module] = []
        chan = IMAGE_CHANNELS + SVBRDF_CHANNELS
        for i in range(n_layers):
            nxt = base_channels * 2 ** min(i, 3)
            layers += [nn.Conv2d(chan, nxt, 4, stride=2, padding=1), nn.LeakyReLU(0.2)]
            chan = nxt
        layers += [nn.Conv2d(chan, chan, 3, padding=1), nn.LeakyReLU(0.2), nn.Conv2d(chan, 1, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def config(self) -> dict:
        """The constructor arguments as a plain dict: ``PatchCritic(**cfg)``."""
        return dict(self._config)

    def count_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad)

    def forward(self, image: torch.Tensor, encoded_maps: torch.Tensor) -> torch.Tensor:
        if encoded_maps.shape[1] != SVBRDF_CHANNELS or image.shape[1] != IMAGE_CHANNELS:
            raise ValueError(
                f"critic: expected image [B, 3, H, W] and maps [B, 10, H, W], "
                f"got {tuple(image.shape)} and {tuple(encoded_maps.shape)}"
            )
        x = torch.cat([transform_input(image, self.input_scale), encoded_maps], dim=1)
        return self.net(x)
