"""Validation figures for train.py's per-epoch curves, in numpy.

They follow `bipm eval`'s definitions (docs/generator.md, lib/infer/eval_metrics.cc)
closely enough for curves, not bit for bit (OpenCV's fixed-point grey
conversion is approximated by rounding): PSNR with peak 255 over the label's
coverage mask, and the fixed bright-paint detector's marking recall and
precision against the ground-truth marking mask in the common region (mask AND
IPM non-black, eroded 3x3), counts pooled over the pairs. The numbers that
count come from `bipm eval` on the exported model."""

import numpy as np


def to_u8(t):
    """(3, H, W) tensor or array in [-1, 1] (BGR) -> (H, W, 3) uint8, rounded
    like cv::Mat::convertTo(CV_8U, 127.5, 127.5)."""
    a = t.detach().cpu().numpy() if hasattr(t, "detach") else np.asarray(t)
    return np.clip(np.rint((a.transpose(1, 2, 0) + 1.0) * 127.5), 0, 255).astype(np.uint8)


def grey(bgr):
    b, g, r = (bgr[..., k].astype(np.float64) for k in range(3))
    return np.rint(0.114 * b + 0.587 * g + 0.299 * r)


def psnr(a, b, mask):
    """PSNR (peak 255) of two uint8 BGR images over mask != 0; NaN when empty."""
    m = mask != 0
    n = int(m.sum())
    if n == 0:
        return float("nan")
    d = a.astype(np.float64) - b.astype(np.float64)
    mse = float((d * d)[m].sum()) / (3.0 * n)
    return 100.0 if mse <= 1e-10 else 10.0 * np.log10(255.0 * 255.0 / mse)


def box_mean(img, k=31):
    """Mean over a k x k window, mirrored border (OpenCV BORDER_REFLECT)."""
    r = k // 2
    p = np.pad(img, r, mode="symmetric")
    c = np.zeros((p.shape[0] + 1, p.shape[1] + 1))
    c[1:, 1:] = p.cumsum(0).cumsum(1)
    h, w = img.shape
    s = c[k:k + h, k:k + w] - c[0:h, k:k + w] - c[k:k + h, 0:w] + c[0:h, 0:w]
    return s / float(k * k)


def detect_paint(bgr, threshold=170, contrast=25):
    g = grey(bgr)
    return (g >= threshold) & (g - box_mean(g) >= contrast)


def erode3(m):
    p = np.pad(m, 1, mode="constant", constant_values=False)
    out = np.ones_like(m, dtype=bool)
    h, w = m.shape
    for dy in range(3):
        for dx in range(3):
            out &= p[dy:dy + h, dx:dx + w]
    return out


def common_region(mask, ipm):
    return erode3((mask != 0) & (grey(ipm) > 0))


class MarkingCounter:
    """Pooled TP / FP / FN of detected paint against the GT marking mask."""

    def __init__(self):
        self.tp = self.fp = self.fn = 0

    def add(self, image, region, gtmark):
        p, g = detect_paint(image), gtmark != 0
        self.tp += int((region & p & g).sum())
        self.fp += int((region & p & ~g).sum())
        self.fn += int((region & ~p & g).sum())

    def recall(self):
        return self.tp / (self.tp + self.fn) if self.tp + self.fn else float("nan")

    def precision(self):
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else float("nan")
