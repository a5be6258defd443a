"""Incremental Spatial Transformer (IST) generator of Bruls et al. (IV 2019),
its multi-scale PatchGAN discriminators and the training losses.

Conventions (see docs/generator.md):
- Images are BGR (as the C++ side reads them), scaled to [-1, 1].
- Normalised coordinates follow torch.grid_sample with align_corners=False:
  pixel centre u of a W-wide map sits at x = (2u + 1) / W - 1.
- A spatial transformer's matrix M maps an OUTPUT normalised point
  (x, y, 1) to the INPUT point it samples: p = M (x, y, 1), sample at
  (p0 / p2, p1 / p2). Points with p2 <= ST_MIN_DEPTH sample zero.
"""

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

ST_MIN_DEPTH = 1e-6


# ----------------------------------------------------------------------------
# Geometry: the reference chain of M_locref matrices.


def normaliser(width, height):
    """Pixel (u, v, 1) -> normalised (x, y, 1), align_corners=False."""
    return np.array([[2.0 / width, 0.0, 1.0 / width - 1.0],
                     [0.0, 2.0 / height, 1.0 / height - 1.0],
                     [0.0, 0.0, 1.0]])


def normalised_bev_from_front(bev_from_front, front_w, front_h, bev_cols, bev_rows):
    h = np.asarray(bev_from_front, dtype=np.float64).reshape(3, 3)
    return normaliser(bev_cols, bev_rows) @ h @ np.linalg.inv(normaliser(front_w, front_h))


def matrix_root(m, n):
    """Principal real n-th root of a 3x3 homography (scaled to det = 1).

    Uses the eigendecomposition; refuses matrices whose root is not real
    (a negative real eigenvalue) or that are not diagonalisable enough."""
    m = np.asarray(m, dtype=np.float64)
    det = np.linalg.det(m)
    if abs(det) < 1e-12:
        raise ValueError("homography is singular")
    m = m / np.cbrt(det)  # det = 1; the sign of a homography is irrelevant
    w, v = np.linalg.eig(m.astype(np.complex128))
    for value in w:
        if abs(value.imag) < 1e-9 * max(1.0, abs(value)) and value.real < 0:
            raise ValueError("homography has a negative eigenvalue: no real root")
    if np.linalg.cond(v) > 1e8:
        raise ValueError("homography is not diagonalisable")
    root = v @ np.diag(w ** (1.0 / n)) @ np.linalg.inv(v)
    if np.max(np.abs(root.imag)) > 1e-6 * np.max(np.abs(root.real)):
        raise ValueError("matrix root is not real")
    root = root.real
    check = np.linalg.matrix_power(root, n)
    if not np.allclose(check, m, atol=1e-6 * np.max(np.abs(m))):
        raise ValueError("matrix root does not reproduce the homography")
    return root


def oriented_sampling_matrix(sampling):
    """Scales a BEV->front sampling homography to det = 1 with positive depth
    at the BEV centre, the sign the spatial transform's validity test needs."""
    sampling = np.asarray(sampling, dtype=np.float64)
    if sampling[2, 2] <= 0:  # depth at the normalised BEV centre (0, 0, 1)
        sampling = -sampling
    det = np.linalg.det(sampling)
    if det <= 0:
        raise ValueError("bev_from_front mirrors the image (det < 0 after orienting)")
    return sampling / np.cbrt(det)


def reference_chain(bev_from_front, front_w, front_h, bev_cols, bev_rows, steps):
    """M_locref for each of `steps` blocks: equal steps S with S^steps equal to
    the sampling matrix front_norm_from_bev_norm, so the chain of blocks sends
    the frontal view to the top-down view."""
    hn = normalised_bev_from_front(bev_from_front, front_w, front_h, bev_cols, bev_rows)
    sampling = oriented_sampling_matrix(np.linalg.inv(hn))
    step = matrix_root(sampling, steps)
    return [step.copy() for _ in range(steps)]


# ----------------------------------------------------------------------------
# The spatial transform op (exported as the custom ONNX op bipm::SpatialTransform).


def perspective_grid(matrix, out_h, out_w):
    """matrix: (N, 3, 3) sampling matrices. Returns the (N, out_h, out_w, 2) grid
    for grid_sample; invalid points (depth <= ST_MIN_DEPTH) are sent to -2
    (outside, so they sample zero)."""
    dtype, device = matrix.dtype, matrix.device
    ys = (2.0 * torch.arange(out_h, dtype=dtype, device=device) + 1.0) / out_h - 1.0
    xs = (2.0 * torch.arange(out_w, dtype=dtype, device=device) + 1.0) / out_w - 1.0
    y, x = torch.meshgrid(ys, xs, indexing="ij")
    m = matrix.reshape(-1, 9, 1, 1)
    px = m[:, 0] * x + m[:, 1] * y + m[:, 2]
    py = m[:, 3] * x + m[:, 4] * y + m[:, 5]
    pw = m[:, 6] * x + m[:, 7] * y + m[:, 8]
    valid = pw > ST_MIN_DEPTH
    safe_w = torch.where(valid, pw, torch.ones_like(pw))
    gx = torch.where(valid, px / safe_w, torch.full_like(px, -2.0))
    gy = torch.where(valid, py / safe_w, torch.full_like(py, -2.0))
    return torch.stack([gx, gy], dim=-1)


def spatial_transform(x, pert, ref, out_h, out_w):
    """The exact semantics of bipm::SpatialTransform.

    x: (N, C, H, W); pert: (N, 9) row-major M_locpert; ref: (3, 3) M_locref.
    M_loc = ref @ pert; bilinear sampling, zero padding, align_corners=False."""
    m = torch.matmul(ref.to(x.dtype), pert.reshape(-1, 3, 3))
    grid = perspective_grid(m, out_h, out_w)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


class SpatialTransformFunction(torch.autograd.Function):
    """Wraps spatial_transform so the ONNX exporter emits one custom node."""

    @staticmethod
    def forward(ctx, x, pert, ref_values, out_h, out_w, batch, channels):  # pylint: disable=arguments-differ
        ref = torch.tensor(ref_values, dtype=x.dtype, device=x.device).reshape(3, 3)
        return spatial_transform(x, pert, ref, out_h, out_w)

    @staticmethod
    def backward(ctx, grad):  # only export goes through this class
        raise RuntimeError("SpatialTransformFunction is for inference/export only")

    @staticmethod
    def symbolic(g, x, pert, ref_values, out_h, out_w, batch, channels):
        out = g.op("bipm::SpatialTransform", x, pert, ref_f=[float(v) for v in ref_values],
                   out_h_i=int(out_h), out_w_i=int(out_w))
        # torch 1.13 does not infer shapes through custom ops; without this the
        # following InstanceNorm loses its channel count.
        out.setType(x.type().with_sizes([int(batch), int(channels), int(out_h), int(out_w)]))
        return out


# ----------------------------------------------------------------------------
# Generator.


class _InstanceNormExport(torch.autograd.Function):
    """Emits InstanceNormalization with the channel count known from the
    module: torch 1.13 loses shapes after a custom op and its own symbolic
    then refuses to export InstanceNorm."""

    @staticmethod
    def forward(ctx, x, channels, eps):  # pylint: disable=arguments-differ
        return F.instance_norm(x, eps=eps)

    @staticmethod
    def symbolic(g, x, channels, eps):
        scale = g.op("Constant", value_t=torch.ones(int(channels)))
        bias = g.op("Constant", value_t=torch.zeros(int(channels)))
        return g.op("InstanceNormalization", x, scale, bias, epsilon_f=float(eps))


class InstanceNorm2d(nn.InstanceNorm2d):
    """nn.InstanceNorm2d (affine=False) that exports without shape information."""

    def __init__(self, channels):
        super().__init__(channels, affine=False, track_running_stats=False)

    def forward(self, x):  # pylint: disable=arguments-renamed
        if torch.onnx.is_in_onnx_export():
            return _InstanceNormExport.apply(x, self.num_features, self.eps)
        return super().forward(x)


class _ReflectionPadExport(torch.autograd.Function):
    """Emits Pad(mode=reflect) with constant pads (the stock symbolic builds
    the pads at run time when the rank is unknown, which OpenCV cannot load)."""

    @staticmethod
    def forward(ctx, x, pad):  # pylint: disable=arguments-differ
        return F.pad(x, (pad, pad, pad, pad), mode="reflect")

    @staticmethod
    def symbolic(g, x, pad):
        pads = g.op("Constant", value_t=torch.tensor([0, 0, pad, pad, 0, 0, pad, pad], dtype=torch.int64))
        return g.op("Pad", x, pads, mode_s="reflect")


class ReflectionPad2d(nn.ReflectionPad2d):
    def __init__(self, pad):
        super().__init__(pad)
        self.pad = int(pad)

    def forward(self, x):  # pylint: disable=arguments-renamed
        if torch.onnx.is_in_onnx_export():
            return _ReflectionPadExport.apply(x, self.pad)
        return super().forward(x)


def norm_layer(channels):
    return InstanceNorm2d(channels)


class ResnetBlock(nn.Module):
    def __init__(self, dim):
        super().__init__()
        self.conv_block = nn.Sequential(
            ReflectionPad2d(1), nn.Conv2d(dim, dim, 3), norm_layer(dim), nn.ReLU(True),
            ReflectionPad2d(1), nn.Conv2d(dim, dim, 3), norm_layer(dim))

    def forward(self, x):
        return x + self.conv_block(x)


class SpatialTransformer(nn.Module):
    """Localisation net -> M_locpert (identity at initialisation); samples the
    input into an (out_h, out_w) map with M_loc = M_locref @ M_locpert."""

    def __init__(self, channels, ref, out_h, out_w, loc_channels=32):
        super().__init__()
        self.out_h, self.out_w = int(out_h), int(out_w)
        self.channels = int(channels)
        self.export_batch = 1  # the exported graph has a fixed batch of 1
        self.register_buffer("ref", torch.as_tensor(np.asarray(ref), dtype=torch.float32))
        self.loc = nn.Sequential(
            nn.Conv2d(channels, loc_channels, 3, padding=1), nn.ReLU(True),
            nn.Conv2d(loc_channels, loc_channels, 3, stride=2, padding=1), nn.ReLU(True),
            nn.AdaptiveAvgPool2d(1), nn.Flatten(1))
        self.fc = nn.Linear(loc_channels, 9)
        nn.init.zeros_(self.fc.weight)
        with torch.no_grad():
            self.fc.bias.copy_(torch.eye(3).flatten())

    def perturbation(self, x):
        return self.fc(self.loc(x))

    def forward(self, x):
        pert = self.perturbation(x)
        if torch.onnx.is_in_onnx_export():
            ref_values = tuple(float(v) for v in self.ref.flatten().tolist())
            return SpatialTransformFunction.apply(x, pert, ref_values, self.out_h, self.out_w,
                                                  self.export_batch, self.channels)
        return spatial_transform(x, pert, self.ref, self.out_h, self.out_w)


class STResBlock(nn.Module):
    def __init__(self, dim, ref, out_h, out_w, loc_channels):
        super().__init__()
        self.st = SpatialTransformer(dim, ref, out_h, out_w, loc_channels)
        self.res = ResnetBlock(dim)

    def forward(self, x):
        return self.res(self.st(x))


class ISTGenerator(nn.Module):
    """pix2pixHD global generator with N_STRes spatial-transformer + ResNet
    blocks in the bottleneck. Input (N, 3, front_h, front_w), output
    (N, 3, bev_rows, bev_cols), both BGR in [-1, 1]."""

    def __init__(self, front_w, front_h, bev_cols, bev_rows, bev_from_front, ngf=32,
                 n_downsample=4, n_blocks=6, loc_channels=32, input_nc=3, output_nc=3,
                 image_skip=False):
        super().__init__()
        factor = 2 ** n_downsample
        for name, value in (("front width", front_w), ("front height", front_h),
                            ("BEV cols", bev_cols), ("BEV rows", bev_rows)):
            if value % factor:
                raise ValueError(f"{name} {value} must be a multiple of {factor}")
        self.config = dict(front_w=front_w, front_h=front_h, bev_cols=bev_cols, bev_rows=bev_rows,
                           bev_from_front=[float(v) for v in np.asarray(bev_from_front).flatten()],
                           ngf=ngf, n_downsample=n_downsample, n_blocks=n_blocks,
                           loc_channels=loc_channels, input_nc=input_nc, output_nc=output_nc,
                           image_skip=bool(image_skip))
        layers = [ReflectionPad2d(3), nn.Conv2d(input_nc, ngf, 7), norm_layer(ngf), nn.ReLU(True)]
        for i in range(n_downsample):
            c = ngf * 2 ** i
            layers += [nn.Conv2d(c, 2 * c, 3, stride=2, padding=1), norm_layer(2 * c), nn.ReLU(True)]
        self.encoder = nn.Sequential(*layers)
        dim = ngf * factor
        self.refs = reference_chain(bev_from_front, front_w, front_h, bev_cols, bev_rows, n_blocks)
        self.blocks = nn.Sequential(*[
            STResBlock(dim, ref, bev_rows // factor, bev_cols // factor, loc_channels)
            for ref in self.refs])
        layers = []
        for i in range(n_downsample):
            c = ngf * 2 ** (n_downsample - i)
            layers += [nn.ConvTranspose2d(c, c // 2, 3, stride=2, padding=1, output_padding=1),
                       norm_layer(c // 2), nn.ReLU(True)]
        layers += [ReflectionPad2d(3), nn.Conv2d(ngf, output_nc, 7), nn.Tanh()]
        self.decoder = nn.Sequential(*layers)
        self.skip = None
        if image_skip:
            # The input warped in one step by the whole chain (the homography
            # IPM at the BEV size) plus the decoder's residual, which starts
            # at zero: training begins at the IPM and learns what the label
            # adds (sharp far road, no stretched objects). The same custom op
            # exports it, with a fixed identity perturbation.
            if input_nc != output_nc:
                raise ValueError("image_skip needs input_nc == output_nc")
            full = np.linalg.multi_dot(self.refs) if len(self.refs) > 1 else self.refs[0]
            self.skip = SpatialTransformer(input_nc, full, bev_rows, bev_cols, 1)
            for param in self.skip.parameters():
                param.requires_grad_(False)
            last = self.decoder[-2]
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)

    def forward(self, x):
        out = self.decoder(self.blocks(self.encoder(x)))
        if self.skip is None:
            return out
        return self.skip(x) + out

    def transform_image(self, image, perturbations=None):
        """Debugging path: applies only the chain of spatial transformers (with
        identity perturbations unless given) to an image, at full resolution.
        Intermediate maps have the BEV size. Returns the BEV-sized result."""
        x = image
        n = image.shape[0]
        for k, block in enumerate(self.blocks):
            pert = torch.eye(3).flatten().repeat(n, 1) if perturbations is None else perturbations[k]
            x = spatial_transform(x, pert, block.st.ref, self.config["bev_rows"], self.config["bev_cols"])
        return x


# ----------------------------------------------------------------------------
# Discriminators (pix2pixHD NLayerDiscriminator with intermediate features).


class NLayerDiscriminator(nn.Module):
    def __init__(self, input_nc, ndf=64, n_layers=3):
        super().__init__()
        kw, pad = 4, 2
        seqs = [[nn.Conv2d(input_nc, ndf, kw, stride=2, padding=pad), nn.LeakyReLU(0.2, True)]]
        nf = ndf
        for n in range(1, n_layers):
            prev, nf = nf, min(nf * 2, 512)
            seqs.append([nn.Conv2d(prev, nf, kw, stride=2, padding=pad), norm_layer(nf),
                         nn.LeakyReLU(0.2, True)])
        prev, nf = nf, min(nf * 2, 512)
        seqs.append([nn.Conv2d(prev, nf, kw, stride=1, padding=pad), norm_layer(nf),
                     nn.LeakyReLU(0.2, True)])
        seqs.append([nn.Conv2d(nf, 1, kw, stride=1, padding=pad)])
        self.layers = nn.ModuleList([nn.Sequential(*s) for s in seqs])

    def forward(self, x):
        features = []
        for layer in self.layers:
            x = layer(x)
            features.append(x)
        return features  # last entry is the patch prediction


class MultiscaleDiscriminator(nn.Module):
    def __init__(self, input_nc, ndf=64, n_layers=3, num_d=3):
        super().__init__()
        self.discriminators = nn.ModuleList(
            [NLayerDiscriminator(input_nc, ndf, n_layers) for _ in range(num_d)])
        self.downsample = nn.AvgPool2d(3, stride=2, padding=1, count_include_pad=False)

    def forward(self, x):
        results = []
        for i, d in enumerate(self.discriminators):
            if i:
                x = self.downsample(x)
            results.append(d(x))
        return results


# ----------------------------------------------------------------------------
# Losses.


def layer_weights(count):
    """1 / w_i with w_i = 2^(l - i), i = 1..l: the deepest layer weighs 1."""
    return [1.0 / 2 ** (count - i) for i in range(1, count + 1)]


def lsgan_loss(results, target_is_real):
    loss = 0.0
    for features in results:
        pred = features[-1]
        target = torch.ones_like(pred) if target_is_real else torch.zeros_like(pred)
        loss = loss + F.mse_loss(pred, target)
    return loss / len(results)


def feature_matching_loss(fake_results, real_results, n_layers):
    weights = layer_weights(n_layers)
    loss = 0.0
    for fake, real in zip(fake_results, real_results):
        feats_fake, feats_real = fake[:-1], real[:-1]
        if len(feats_fake) < n_layers:
            raise ValueError(f"discriminator has only {len(feats_fake)} feature layers")
        for w, f, r in zip(weights, feats_fake[:n_layers], feats_real[:n_layers]):
            loss = loss + w * F.l1_loss(f, r.detach())
    return loss / len(fake_results)


# torchvision's VGG16 "features" layout; indices of relu1_2, relu2_2, relu3_3,
# relu4_3, relu5_3.
VGG16_CFG = [64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M"]
VGG16_TAPS = [3, 8, 15, 22, 29]


class VGG16Features(nn.Module):
    """Same module layout as torchvision.models.vgg16().features, so a
    torchvision state dict ("features.N.weight") loads directly."""

    def __init__(self, n_layers):
        super().__init__()
        if not 1 <= n_layers <= len(VGG16_TAPS):
            raise ValueError("VGG layers must be 1..5")
        layers, c = [], 3
        for v in VGG16_CFG:
            if v == "M":
                layers.append(nn.MaxPool2d(2, 2))
            else:
                layers += [nn.Conv2d(c, v, 3, padding=1), nn.ReLU(inplace=False)]
                c = v
        self.taps = VGG16_TAPS[:n_layers]
        self.features = nn.Sequential(*layers[:self.taps[-1] + 1])
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))

    def load_torchvision(self, path):
        state = torch.load(path, map_location="cpu")
        if "state_dict" in state:
            state = state["state_dict"]
        own = {k: v for k, v in state.items() if k.startswith("features.")}
        wanted = self.features.state_dict().keys()
        missing = [k for k in wanted if "features." + k not in own]
        if missing:
            raise ValueError(f"{path}: not a torchvision VGG16 state dict (missing {missing[:3]})")
        self.features.load_state_dict({k: own["features." + k] for k in wanted})

    def forward(self, bgr):
        rgb = bgr.flip(1)
        x = ((rgb + 1.0) * 0.5 - self.mean) / self.std
        out = []
        for i, layer in enumerate(self.features):
            x = layer(x)
            if i in self.taps:
                out.append(x)
        return out


def vgg_loss(vgg, fake, real):
    weights = layer_weights(len(vgg.taps))
    loss = 0.0
    for w, f, r in zip(weights, vgg(fake), vgg(real)):
        loss = loss + w * F.l1_loss(f, r.detach())
    return loss


# Pixel losses on the label's coverage (the CPU recipe's stand-in for the
# perceptual loss when no pretrained VGG16 exists). mask: (N, 1, H, W), 1 =
# covered; uncovered cells contribute nothing (and get no gradient).


def masked_l1_loss(fake, real, mask):
    """Mean |fake - real| over covered cells and channels (0 when none)."""
    w = mask.expand_as(fake)
    return (w * (fake - real).abs()).sum() / w.sum().clamp_min(1.0)


def image_gradients(x):
    """Forward differences along columns (dx) and rows (dy)."""
    return x[..., :, 1:] - x[..., :, :-1], x[..., 1:, :] - x[..., :-1, :]


def masked_gradient_loss(fake, real, mask):
    """Mean |grad fake - grad real| over the differences whose two cells are
    both covered (x and y together; 0 when none)."""
    fdx, fdy = image_gradients(fake)
    rdx, rdy = image_gradients(real)
    mx = (mask[..., :, 1:] * mask[..., :, :-1]).expand_as(fdx)
    my = (mask[..., 1:, :] * mask[..., :-1, :]).expand_as(fdy)
    total = (mx * (fdx - rdx).abs()).sum() + (my * (fdy - rdy).abs()).sum()
    return total / (mx.sum() + my.sum()).clamp_min(1.0)


def count_parameters(module):
    return sum(p.numel() for p in module.parameters())
