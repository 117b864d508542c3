"""The environmental dreamer of KED (section 3.2): encoder E, decoder G, discriminator D, mapping M.

E splits an equirectangular panorama into a texture code f^T and a semantic code f^S. f^T is
shallow and wide: a few convolutions, many channels, pooled over azimuth into a handful of
elevation bands (floor, walls, ceiling), so that it carries no layout and one code can dress
every view of a room whatever the camera heading. f^S is deep and narrow: a stride-8 (4, 2) map
with a few channels after residual blocks. G decodes the concatenation [f^T, f^S]; D is a patch
discriminator; M maps f^T to the global texture vector of eq. 4.

With ``decoder="modulate"`` f^S also carries A's standardised luminance at full resolution and G
outputs per-pixel colour gains and offsets for it instead of the image, so the swap keeps A's
edges by construction; with ``colour_stats`` f^T also carries each elevation band's colour
statistics, which G's output is matched to (see ``Decoder``). With ``class_stats`` the matching is
per semantic class instead: a panorama tensor then carries its class map as a fourth channel
(``with_classes``), f^T the colour statistics of each class of B's view, f^S A's class map, and G
matches each class of its output to B's statistics of that class.

Panoramas wrap around horizontally, so every convolution pads circularly along the width
(zeros along the height), which makes the whole model equivariant to heading rotations by a
multiple of its stride.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from stages.dreamer.fidelity import MIN_CLASS_PIXELS  # a class B's view shows on fewer pixels: as transfer.py
from stages.world.catalog import MPCAT40

STATS = 6
"""Colour statistics per elevation band with ``colour_stats``: RGB mean, then RGB spread."""

CLASS_STATS = 7
"""Per semantic class with ``class_stats``: RGB mean, RGB spread, and whether B's view shows the class."""
NUM_CLASSES = len(MPCAT40)
"""Class ids of the class maps (mpcat40, 0 = void); a larger id counts as the last class."""

STRIDE = 8
"""The deepest downsampling of the semantic code; panorama sides must be multiples of 2 * STRIDE
(the texture branch goes one stride further)."""


@dataclass
class DreamerNetConfig:
    channels: tuple[int, int, int] = (32, 64, 128)
    """Channels after each stride-2 stage of E (and, mirrored, of G)."""
    sem_channels: int = 8
    """Channels of the semantic code f^S (narrow)."""
    sem_blocks: int = 1
    """Residual blocks at stride 8 in E's semantic branch (deep)."""
    tex_branch: tuple[int, int, int] = (16, 32, 64)
    """Channels of the first three stride-2 convolutions of the texture branch (shallow)."""
    tex_channels: int = 256
    """Channels of the texture code f^T (wide), after a fourth stride-2 convolution."""
    tex_rows: int = 4
    """Elevation bands f^T keeps after pooling over azimuth."""
    dec_blocks: int = 1
    """Residual blocks at stride 8 in G."""
    tex_dim: int = 128
    """Size of M's global texture vector."""
    disc_channels: tuple[int, int, int] = (32, 64, 128)
    """Channels of D's stride-2 stages."""
    sem_stride: int = 8
    """Downsampling of f^S: 8 (three stride-2 stages), 4 or 2 (a code at 2 or 4 times the resolution)."""
    upsample: str = "shuffle"
    """How G doubles its resolution: "shuffle" (a convolution to 4x the channels, then pixel
    shuffle) or "resize" (bilinear upsampling, wrapping the width, then a convolution)."""
    tex_every_stage: bool = False
    """f^T enters every stage of G and its output (a per-band bias), not only its first layer."""
    decoder: str = "synth"
    """What G outputs: "synth" (the RGB image itself) or "modulate" (per-pixel affine colour
    parameters applied to the structure map f^S carries: A's standardised luminance, so that
    layout and edges come from A and colour only from f^T)."""
    colour_stats: bool = False
    """f^T also carries each elevation band's RGB mean and spread, and a modulating G matches
    its output's to them band by band (AdaIN on the image): B's colours then have a direct path
    into the swap, and what G learns is the layout-dependent remainder."""
    class_stats: bool = False
    """Match per semantic class, not per elevation band: panoramas carry their class map as a
    fourth channel, f^T B's RGB mean and spread per class, f^S A's class map, and a modulating
    G's output is matched class by class (the classical transfer's statistics, with G's learned
    image inside them instead of A's)."""

    def tex_width(self) -> int:
        """Channels of f^T: the learned code, then 6 colour statistics with ``colour_stats``, then
        7 per class with ``class_stats``."""
        return self.tex_channels + STATS * self.colour_stats + CLASS_STATS * NUM_CLASSES * self.class_stats

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> "DreamerNetConfig":
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


class PanoConv(nn.Conv2d):
    """A convolution that pads circularly along the width and with zeros along the height.

    For 3x3 kernels it convolves with zero padding on both axes and then adds what the wrapped
    columns contribute to the first and last output columns (two convolutions one column wide).
    That is the same function as padding circularly first, without copying the whole input
    into a padded tensor, which took 12% of generation time.
    """

    def __init__(self, cin: int, cout: int, k: int = 3, stride: int = 1, bias: bool = True):
        super().__init__(cin, cout, k, stride=stride, padding=(k // 2, 0), bias=bias)
        self.wrap = k // 2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.wrap != 1:
            if self.wrap:
                x = F.pad(x, (self.wrap, self.wrap, 0, 0), mode="circular")
            return super().forward(x)
        s, w = self.stride[1], x.shape[-1]
        out = F.conv2d(x, self.weight, self.bias, self.stride, (1, 1))
        edge = (self.stride[0], 1)
        # Output column 0 reads input column -1, which is column w - 1.
        out[..., :1] += F.conv2d(x[..., w - 1:], self.weight[..., :1], None, edge, (1, 0))
        # The last output column reads column w (column 0) when (w - 1) is a multiple of s.
        if (w - 1) % s == 0:
            out[..., -1:] += F.conv2d(x[..., :1], self.weight[..., 2:], None, edge, (1, 0))
        return out


class ResBlock(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.conv1 = PanoConv(c, c)
        self.conv2 = PanoConv(c, c)
        # Starting each block near identity keeps an un-normalised stack trainable.
        nn.init.zeros_(self.conv2.bias)
        self.conv2.weight.data.mul_(0.1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv2(F.relu(self.conv1(x), inplace=True))


class Encoder(nn.Module):
    """Two branches over one panorama.

    The texture branch (shallow, wide) reads the RGB image through four stride-2 convolutions
    and pools over azimuth. The semantic branch (deep, narrow) reads the image's luminance,
    standardised per panorama, so it cannot carry hue, tone or contrast: those reach G only
    through f^T, which is what lets f_B^T re-dress A's semantics. Each channel of f^S is also
    normalised over the panorama, for the same reason.
    """

    def __init__(self, cfg: DreamerNetConfig):
        super().__init__()
        t1, t2, t3 = cfg.tex_branch
        self.tex_convs = nn.ModuleList([PanoConv(3, t1, stride=2), PanoConv(t1, t2, stride=2),
                                        PanoConv(t2, t3, stride=2), PanoConv(t3, cfg.tex_channels, stride=2)])
        self.tex_rows = cfg.tex_rows
        self.colour_stats, self.class_stats = cfg.colour_stats, cfg.class_stats
        widths = semantic_widths(cfg)
        self.sem_convs = nn.ModuleList([PanoConv(cin, cout, stride=2) for cin, cout in zip((1, *widths), widths)])
        self.sem_blocks = nn.Sequential(*(ResBlock(widths[-1]) for _ in range(cfg.sem_blocks)))
        self.sem_head = nn.Conv2d(widths[-1], cfg.sem_channels, 1)
        self.modulate, self.sem_stride = modulating(cfg), cfg.sem_stride
        self.register_buffer("luma", torch.tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1), persistent=False)

    def texture(self, images: torch.Tensor) -> torch.Tensor:
        """[B,3,H,W] in [0,1] (with ``class_stats`` [B,4,H,W], the class map last) -> f^T [B,Ct,rows,1]."""
        rgb = images[:, :3]
        x = rgb * 2 - 1
        for conv in self.tex_convs:
            x = F.relu(conv(x), inplace=True)
        # Mean over azimuth first: a heading rotation of the panorama leaves f^T unchanged.
        code = F.adaptive_avg_pool2d(x.mean(dim=3, keepdim=True), (self.tex_rows, 1))
        parts = [code]
        if self.colour_stats:
            parts.append(band_stats(rgb, self.tex_rows).to(code.dtype))
        if self.class_stats:
            # Per class, one vector for the whole view, repeated on every elevation row.
            per_class = class_targets(rgb.float(), class_map(images))
            parts.append(per_class.flatten(1)[..., None, None].expand(-1, -1, self.tex_rows, 1).to(code.dtype))
        return torch.cat(parts, dim=1) if len(parts) > 1 else code

    def semantic(self, images: torch.Tensor) -> torch.Tensor:
        """[B,3,H,W] in [0,1] -> f^S [B,Cs,H/s,W/s], s = ``sem_stride``; with the modulating
        decoder, [B,Cs+s*s,H/s,W/s]: the code, then the structure map (``structure_map``); with
        ``class_stats`` s*s channels more, A's class map packed the same way."""
        luma = F.instance_norm((images[:, :3] * self.luma.to(images.dtype)).sum(1, keepdim=True))
        x = luma
        for conv in self.sem_convs:
            x = F.relu(conv(x), inplace=True)
        code = F.instance_norm(self.sem_head(self.sem_blocks(x)))
        if not self.modulate:
            return code
        # The full-resolution luminance (and class map) rides along as s*s channels at the code's
        # stride (space to depth), so f^S stays one tensor that batches, splits and indexes as before.
        parts = [code, F.pixel_unshuffle(luma, self.sem_stride).to(code.dtype)]
        if self.class_stats:
            parts.append(F.pixel_unshuffle(class_map(images)[:, None].to(code.dtype), self.sem_stride))
        return torch.cat(parts, dim=1)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """E(I) = (f^T, f^S)."""
        return self.texture(images), self.semantic(images)


class Decoder(nn.Module):
    """G: [f^T, f^S] at the semantic code's stride, doubled in resolution until the image's.

    With ``upsample="shuffle"`` each doubling is a convolution to four times the channels and a
    pixel shuffle; each of the four pixels of a 2x2 cell then has weights of its own, which
    shows as a checkerboard (a spectral peak at the Nyquist frequency) until training evens
    them out. With ``"resize"`` each doubling is bilinear upsampling (whose response is zero
    at the new Nyquist frequency) followed by a 3x3 convolution, the same at every pixel.

    With ``decoder="modulate"`` the last layer also reads the structure map of f^S (A's
    standardised luminance L at full resolution) and outputs, per pixel and RGB channel, a
    gain a and an offset b: the image is sigmoid(a * L + b). Edges and layout are then A's by
    construction (they are L's), and what G learns is which colour and contrast each part of
    the layout takes from f^T; L has no hue, tone or contrast of its own to leak. The modulated
    image is then matched to B's colour statistics: per elevation band (``colour_stats``), or
    per class of A's class map (``class_stats``, ``match_classes``), which a sofa and the wall
    behind it need to come out in different colours.
    """

    def __init__(self, cfg: DreamerNetConfig):
        super().__init__()
        widths = semantic_widths(cfg)[::-1]  # deepest first, e.g. (c3, c2, c1)
        top = widths[0]
        self.sem_channels, self.sem_stride = cfg.sem_channels, cfg.sem_stride
        self.modulate = modulating(cfg)
        self.colour_stats, self.class_stats = cfg.colour_stats, cfg.class_stats
        if (self.colour_stats or self.class_stats) and not self.modulate:
            raise ValueError("colour_stats and class_stats need decoder 'modulate'")
        # G's first layer is a 1x1 convolution of [f^T, f^S]. It is linear, so it splits into
        # a map of f^T (applied on its few rows, then broadcast) plus a map of f^S: the same
        # function as convolving the broadcast concatenation, at a fraction of the cost.
        self.mix_tex = nn.Conv2d(cfg.tex_width(), top, 1)
        self.mix_sem = nn.Conv2d(cfg.sem_channels, top, 1, bias=False)
        self.blocks = nn.Sequential(*(ResBlock(top) for _ in range(cfg.dec_blocks)))
        self.resize = cfg.upsample == "resize"
        if cfg.upsample not in ("shuffle", "resize"):
            raise ValueError(f"upsample must be 'shuffle' or 'resize', not {cfg.upsample!r}")
        pairs = list(zip(widths, widths[1:]))
        out_ch = 6 if self.modulate else 3
        # Each later stage (and the output) gets a bias per elevation band from f^T too, so
        # colour has a short path from B's code to the image instead of one through every layer.
        self.tex_stages = nn.ModuleList([nn.Conv2d(cfg.tex_width(), cout, 1) for _, cout in pairs]
                                        + [nn.Conv2d(cfg.tex_width(), out_ch, 1)]) if cfg.tex_every_stage else None
        if self.resize:
            self.convs = nn.ModuleList([PanoConv(cin, cout) for cin, cout in pairs])
            self.out = PanoConv(widths[-1] + self.modulate, out_ch)
        else:
            self.ups = nn.ModuleList([nn.Conv2d(cin, 4 * cout, 1) for cin, cout in pairs])
            self.convs = nn.ModuleList([PanoConv(cout, cout) for _, cout in pairs])
            # The output layer works at half resolution and unshuffles to RGB: a 3-channel
            # convolution at full resolution would run far below the machine's matmul rate.
            self.out = PanoConv(widths[-1] + 4 * self.modulate, 4 * out_ch)
        if self.modulate:
            # Start as sigmoid(L + b): A's luminance in grey, which training then colours (with
            # a gain near 0 the first steps would show no structure and have none to learn from).
            # The gain's channels come first: 3 at full resolution, 3 x 4 before a pixel shuffle.
            with torch.no_grad():
                self.out.bias[: out_ch // 2 * (1 if self.resize else 4)] = 1.0

    def forward(self, f_tex: torch.Tensor, f_sem: torch.Tensor) -> torch.Tensor:
        """G([f^T, f^S]) -> [B,3,H,W] in [0,1]; f^T may have batch 1 (one code for all)."""
        code = f_sem[:, : self.sem_channels]
        x = F.relu(self.mix_sem(code) + bands(self.mix_tex(f_tex), code.shape[-2]), inplace=True)
        x = self.blocks(x)
        for i, conv in enumerate(self.convs):
            x = conv(upsample_wrapped(x) if self.resize else F.pixel_shuffle(self.ups[i](x), 2))
            if self.tex_stages is not None:
                x = x + bands(self.tex_stages[i](f_tex), x.shape[-2])
            x = F.relu(x, inplace=True)
        luma = structure_map(f_sem, self.sem_channels, self.sem_stride) if self.modulate else None
        if self.resize:
            x = upsample_wrapped(x)
            x = self.out(torch.cat([x, luma.to(x.dtype)], 1) if self.modulate else x)
        else:
            x = self.out(torch.cat([x, F.pixel_unshuffle(luma, 2).to(x.dtype)], 1) if self.modulate else x)
            x = F.pixel_shuffle(x, 2)
        if self.tex_stages is not None:
            x = x + bands(self.tex_stages[-1](f_tex), x.shape[-2])
        if self.modulate:
            gain, offset = x.chunk(2, dim=1)
            x = gain * luma.to(x.dtype) + offset
            if self.class_stats:
                classes = F.pixel_shuffle(f_sem[:, self.sem_channels + self.sem_stride**2 :], self.sem_stride)
                targets = f_tex[:, -CLASS_STATS * NUM_CLASSES :, 0, 0].float().view(-1, NUM_CLASSES, CLASS_STATS)
                return match_classes(x.float(), classes[:, 0].round().long(), targets).clamp(0, 1).to(x.dtype)
            if self.colour_stats:
                return match_bands(x, f_tex[:, -STATS:].to(x.dtype)).clamp(0, 1)
        return torch.sigmoid(x)


def band_stats(images: torch.Tensor, rows: int) -> torch.Tensor:
    """[B,3,H,W] -> [B,6,rows,1]: per elevation band (rows of equal height), the RGB mean and
    standard deviation over the band's pixels."""
    mean = F.adaptive_avg_pool2d(images.mean(3, keepdim=True), (rows, 1))
    square = F.adaptive_avg_pool2d(images.square().mean(3, keepdim=True), (rows, 1))
    return torch.cat([mean, (square - mean.square()).clamp_min(0).add(STD_EPS).sqrt()], dim=1)


STD_EPS = 1e-4
"""Added to a band's variance: a flat band is matched in its mean, not divided by zero."""


def match_bands(x: torch.Tensor, stats: torch.Tensor) -> torch.Tensor:
    """``x`` [B,3,H,W] shifted and scaled per channel so that each elevation band has the mean and
    spread ``stats`` [B,6,rows,1] gives. The statistics of both are per band, then stretched over
    the rows (``bands``), so band edges leave no seam."""
    rows = stats.shape[-2]
    own = band_stats(x, rows)
    h = x.shape[-2]
    mean_x, std_x = bands(own[:, :3], h), bands(own[:, 3:], h)
    mean_t, std_t = bands(stats[:, :3], h), bands(stats[:, 3:], h)
    return (x - mean_x) / std_x * std_t + mean_t


def with_classes(rgb: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``rgb`` [B,3,H,W] with the class map of ``like`` (a panorama tensor of the same layout,
    e.g. the A a swap was dreamt on) as its fourth channel; ``rgb`` itself when ``like`` has none."""
    return torch.cat([rgb, like[:, 3:].to(rgb.dtype)], dim=1) if like.shape[1] > 3 else rgb


def class_map(images: torch.Tensor) -> torch.Tensor:
    """The class ids [B,H,W] of a panorama tensor that carries them as its fourth channel."""
    if images.shape[1] != 4:
        raise ValueError(f"a class-aware dreamer needs panoramas with their class map (4 channels), got {images.shape[1]}")
    return images[:, 3].round().long().clamp_(0, NUM_CLASSES - 1)


def _class_moments(x: torch.Tensor, classes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per image and class, the pixel count [B,K] and the RGB mean and spread [B,K,3] of ``x``
    [B,3,H,W] over the pixels ``classes`` [B,H,W] labels so (0 for a class it does not show)."""
    b = x.shape[0]
    px = x.flatten(2).transpose(1, 2)  # [B,HW,3]
    idx = classes.reshape(b, -1)
    count = x.new_zeros(b, NUM_CLASSES).scatter_add_(1, idx, torch.ones_like(idx, dtype=x.dtype))
    where = idx[..., None].expand(-1, -1, 3)
    total = x.new_zeros(b, NUM_CLASSES, 3).scatter_add(1, where, px)
    square = x.new_zeros(b, NUM_CLASSES, 3).scatter_add(1, where, px.square())
    n = count.clamp_min(1)[..., None]
    mean = total / n
    return count, mean, (square / n - mean.square()).clamp_min(0).add(STD_EPS).sqrt()


def class_targets(rgb: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
    """[B,K,7] per class of each view: the RGB mean and spread its swap should take, then 1 if the
    view shows the class on ``MIN_CLASS_PIXELS`` or more, else 0 and the whole view's statistics
    instead (the choice of ``transfer.py``, so that an object A has and B's view lacks still
    takes B's palette)."""
    count, mean, std = _class_moments(rgb, classes)
    whole_mean = rgb.mean((2, 3))
    whole_std = rgb.flatten(2).std(2, unbiased=False).add(STD_EPS)
    shown = (count >= MIN_CLASS_PIXELS).to(rgb.dtype)[..., None]
    mean = shown * mean + (1 - shown) * whole_mean[:, None]
    std = shown * std + (1 - shown) * whole_std[:, None]
    return torch.cat([mean, std, shown], dim=2)


def match_classes(x: torch.Tensor, classes: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """``x`` [B,3,H,W] shifted and scaled per RGB channel, class by class of ``classes`` [B,H,W],
    to the mean and spread of ``targets`` [B,K,7] (``class_targets`` of the texture source)."""
    b, _, h, w = x.shape
    _, mean_x, std_x = _class_moments(x, classes)
    idx = classes.reshape(b, -1, 1).expand(-1, -1, 3)

    def per_pixel(t: torch.Tensor) -> torch.Tensor:  # [B,K,3] -> [B,3,H,W]
        return t.gather(1, idx).transpose(1, 2).reshape(b, 3, h, w)

    scale = per_pixel(targets[..., 3:6] / std_x)
    return (x - per_pixel(mean_x)) * scale + per_pixel(targets[..., :3])


def modulating(cfg: DreamerNetConfig) -> bool:
    if cfg.decoder not in ("synth", "modulate"):
        raise ValueError(f"decoder must be 'synth' or 'modulate', not {cfg.decoder!r}")
    return cfg.decoder == "modulate"


def structure_map(f_sem: torch.Tensor, sem_channels: int, stride: int) -> torch.Tensor:
    """The full-resolution structure map [B,1,H,W] a modulating dreamer's f^S carries after its code."""
    return F.pixel_shuffle(f_sem[:, sem_channels : sem_channels + stride * stride], stride)


def bands(t: torch.Tensor, height: int) -> torch.Tensor:
    """A map of f^T's few elevation rows [B,C,rows,1] stretched to ``height`` rows (it broadcasts
    over the width: f^T knows no heading)."""
    return F.interpolate(t, size=(height, 1), mode="bilinear", align_corners=False)


def upsample_wrapped(x: torch.Tensor) -> torch.Tensor:
    """Bilinear 2x upsampling that wraps around the width (the panorama's heading) like PanoConv.

    One wrapped column each side, upsample, crop: the first and last output columns then
    interpolate towards the far side of the panorama, as every other column does.
    """
    padded = torch.cat([x[..., -1:], x, x[..., :1]], dim=-1)
    return F.interpolate(padded, scale_factor=2, mode="bilinear", align_corners=False)[..., 2:-2]


def semantic_widths(cfg: DreamerNetConfig) -> tuple[int, ...]:
    """Channels of E's semantic stages (and, reversed, G's) down to ``sem_stride``."""
    stages = {2: 1, 4: 2, 8: 3}.get(cfg.sem_stride)
    if stages is None:
        raise ValueError(f"sem_stride must be 2, 4 or 8, not {cfg.sem_stride}")
    return tuple(cfg.channels[:stages])


class Discriminator(nn.Module):
    """Patch discriminator: one logit per stride-8 patch, of the patch being generated.

    KED's eq. 2 writes D as the probability that an image is generated (D is trained to
    raise D(G(E(I))), G to lower it), so a positive logit here means "generated".
    """

    def __init__(self, cfg: DreamerNetConfig):
        super().__init__()
        c1, c2, c3 = cfg.disc_channels
        self.convs = nn.ModuleList([PanoConv(3, c1, stride=2), PanoConv(c1, c2, stride=2), PanoConv(c2, c3, stride=2)])
        self.head = PanoConv(c3, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images * 2 - 1
        for conv in self.convs:
            x = F.leaky_relu(conv(x), 0.2, inplace=True)
        return self.head(x)


class Mapping(nn.Module):
    """M: f^T -> global texture vector.

    The output is batch-normalised without affine parameters: trained on eq. 4 alone, M could
    otherwise map every code to one constant vector, which makes the cosine 1 and the loss void.
    """

    def __init__(self, cfg: DreamerNetConfig):
        super().__init__()
        self.net = nn.Sequential(
            nn.Flatten(), nn.Linear(cfg.tex_width() * cfg.tex_rows, 256), nn.ReLU(inplace=True),
            nn.Linear(256, cfg.tex_dim),
        )
        self.norm = nn.BatchNorm1d(cfg.tex_dim, affine=False)

    def forward(self, f_tex: torch.Tensor) -> torch.Tensor:
        return self.norm(self.net(f_tex))


class Dreamer(nn.Module):
    """E, G, D and M together, so that one state dict and one config describe the dreamer."""

    def __init__(self, cfg: DreamerNetConfig):
        super().__init__()
        self.cfg = cfg
        self.E = Encoder(cfg)
        self.G = Decoder(cfg)
        self.D = Discriminator(cfg)
        self.M = Mapping(cfg)

    def generator_parameters(self) -> list[nn.Parameter]:
        return [*self.E.parameters(), *self.G.parameters(), *self.M.parameters()]

    @torch.no_grad()
    def swap(self, texture_source: torch.Tensor, semantic_source: torch.Tensor) -> torch.Tensor:
        """G([E(texture_source)^T, E(semantic_source)^S]) (panoramas with class maps when ``cfg.class_stats``)."""
        return self.G(self.E.texture(texture_source), self.E.semantic(semantic_source))


def check_resolution(h: int, w: int) -> None:
    if h % (2 * STRIDE) or w % (2 * STRIDE):
        raise ValueError(f"panorama size {h}x{w} must be a multiple of {2 * STRIDE} on both sides")


def checkpoint_dict(model: Dreamer, **extra) -> dict:
    """A checkpoint of plain types only, so that it loads with ``weights_only=True``."""
    return {"kind": "dreamer", "net": model.cfg.to_dict(), "model": model.state_dict(), **extra}


def dreamer_from_checkpoint(ckpt: dict) -> Dreamer:
    model = Dreamer(DreamerNetConfig.from_dict(ckpt["net"]))
    model.load_state_dict(ckpt["model"])
    return model


def for_generation(model: Dreamer, device="cpu") -> Dreamer:
    """``model`` for generation: eval mode, no gradients, weights in channels-last layout.

    With channels-last weights every convolution runs channels-last (its input is converted
    once, its output stays so): oneDNN's CPU convolutions run about 1.5x faster in it at 512x256.
    """
    model = model.to(device, memory_format=torch.channels_last).eval()
    model.requires_grad_(False)
    return model


def load_dreamer(path, device="cpu") -> tuple[Dreamer, dict]:
    """The frozen dreamer of a checkpoint and the checkpoint itself."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    return for_generation(dreamer_from_checkpoint(ckpt), device), ckpt
