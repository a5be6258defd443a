#!/usr/bin/env python3
"""An in-house perceptual network for the CPU recipe (issue 18).

No pretrained VGG16 can be downloaded here, so a small CNN learns, on the
training drives alone, to find road paint in a BEV image: input a label
(masked by its coverage, as the perceptual loss sees it) or a ground-truth
BEV, target `<split>_gtmark`. Its feature maps then stand in for VGG16's in
the perceptual loss (train.py --percep-net FILE, weight --lambda-vgg).

  python3 scripts/ist_gan/perceptual.py --dataset DATASET --out percep.pt \
      [--split train] [--val-split val] [--epochs 8] [--width 16] [--seed 0]
"""

import argparse
import os
import sys
import time

import torch
import torch.nn.functional as F
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dataset import DatasetSpec, read_bgr, read_mask  # noqa: E402

KIND = "bipm-paint-features"


class PaintFeatures(nn.Module):
    """Three conv stages (full, 1/2, 1/4 resolution; width w, 2w, 4w), each
    tapped for the perceptual loss, and an FCN head that sums per-stage 1x1
    logits upsampled to full size: paint lines are one cell wide, so the
    full-resolution stage must carry them."""

    def __init__(self, width=16):
        super().__init__()
        w = width
        self.width = width
        self.stages = nn.ModuleList([
            nn.Sequential(nn.Conv2d(3, w, 3, padding=1), nn.ReLU(), nn.Conv2d(w, w, 3, padding=1), nn.ReLU()),
            nn.Sequential(nn.Conv2d(w, 2 * w, 3, stride=2, padding=1), nn.ReLU()),
            nn.Sequential(nn.Conv2d(2 * w, 4 * w, 3, stride=2, padding=1), nn.ReLU()),
        ])
        self.heads = nn.ModuleList([nn.Conv2d(c, 1, 1) for c in (w, 2 * w, 4 * w)])
        self.taps = list(range(len(self.stages)))  # what vgg_loss counts

    def forward(self, bgr):
        """The tapped feature maps, shallowest first (as VGG16Features)."""
        out, x = [], bgr
        for stage in self.stages:
            x = stage(x)
            out.append(x)
        return out

    def logits(self, bgr):
        feats = self.forward(bgr)
        size = bgr.shape[-2:]
        return sum(F.interpolate(h(f), size=size, mode="bilinear", align_corners=False)
                   for h, f in zip(self.heads, feats))


def load(path, device="cpu"):
    """A frozen PaintFeatures from a file written by this script."""
    state = torch.load(path, map_location=device)
    if not isinstance(state, dict) or state.get("kind") != KIND:
        raise ValueError(f"{path}: not an in-house perceptual network (scripts/ist_gan/perceptual.py)")
    net = PaintFeatures(state["width"])
    net.load_state_dict(state["state_dict"])
    net = net.to(device).eval()
    for prm in net.parameters():
        prm.requires_grad_(False)
    return net


def read_split(root, split):
    """(images, paint targets): each pair twice, as the masked label and as
    the ground truth; paint outside the label's coverage is not a target of
    the masked copy. Needs <split>_gt/ and <split>_gtmark/ (synthetic drives)."""
    spec = DatasetSpec(root)
    w, h = spec.bev_cols, spec.bev_rows
    ids = sorted(os.path.splitext(n)[0] for n in os.listdir(os.path.join(root, f"{split}_B")) if n.endswith(".png"))
    if not ids:
        raise ValueError(f"{root}/{split}_B: no PNG images")
    images, targets = [], []
    for i in ids:
        paths = {sub: os.path.join(root, f"{split}_{sub}", i + ".png") for sub in ("B", "mask", "gt", "gtmark")}
        for p in paths.values():
            if not os.path.isfile(p):
                raise ValueError(f"{p}: missing (pair {i}); the in-house perceptual network needs synthetic "
                                 "drives with ground truth")
        mask = read_mask(paths["mask"], w, h)
        paint = read_mask(paths["gtmark"], w, h)
        images += [read_bgr(paths["B"], w, h) * mask, read_bgr(paths["gt"], w, h)]
        targets += [paint * mask, paint]
    return torch.stack(images), torch.stack(targets)


def paint_scores(net, images, targets):
    """Pooled precision, recall and F1 of logits > 0."""
    with torch.no_grad():
        pred = torch.cat([net.logits(images[i:i + 32]) > 0 for i in range(0, len(images), 32)]).float()
    tp = float((pred * targets).sum())
    precision = tp / max(float(pred.sum()), 1.0)
    recall = tp / max(float(targets.sum()), 1.0)
    f1 = 2 * precision * recall / max(precision + recall, 1e-12)
    return precision, recall, f1


def train(args):
    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    if args.threads:
        torch.set_num_threads(args.threads)
    images, targets = read_split(args.dataset, args.split)
    val = read_split(args.dataset, args.val_split) if args.val_split else None
    net = PaintFeatures(args.width)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    # Paint is a few per cent of the cells: weigh it up to balance the classes.
    frac = float(targets.mean())
    pos_weight = torch.tensor((1.0 - frac) / max(frac, 1e-6))
    t0 = time.time()
    scores = None
    for epoch in range(args.epochs):
        order = torch.randperm(len(images), generator=torch.Generator().manual_seed(args.seed * 1000 + epoch))
        total = 0.0
        for s in range(0, len(order), args.batch_size):
            idx = order[s:s + args.batch_size]
            x, y = images[idx], targets[idx]
            if epoch % 2:  # mirror every other epoch: roads curve both ways
                x, y = x.flip(-1), y.flip(-1)
            loss = F.binary_cross_entropy_with_logits(net.logits(x), y, pos_weight=pos_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss) * len(idx)
        line = f"epoch {epoch}: loss {total / len(images):.4f}, {time.time() - t0:.1f} s"
        if val is not None:
            scores = paint_scores(net, *val)
            line += ", val paint precision {:.3f} recall {:.3f} F1 {:.3f}".format(*scores)
        print(line, flush=True)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    tmp = args.out + ".tmp"
    torch.save({"kind": KIND, "width": args.width, "state_dict": net.state_dict(), "split": args.split,
                "pairs": len(images) // 2, "epochs": args.epochs, "val_paint_prf": scores}, tmp)
    os.replace(tmp, args.out)
    return net, scores


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True)
    p.add_argument("--out", required=True, help="network file (read by train.py --percep-net)")
    p.add_argument("--split", default="train")
    p.add_argument("--val-split", default="", help="split scored after each epoch (paint precision/recall/F1)")
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--width", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=0)
    a = p.parse_args(argv)
    for name in ("epochs", "batch_size", "width"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1")
    return a


def main(argv=None):
    train(parse_args(argv))


if __name__ == "__main__":
    main()
