#!/usr/bin/env python3
"""Trains the Incremental Spatial Transformer GAN on a `bipm pairs` dataset.

Example (GPU machine):
  python3 scripts/ist_gan/train.py --dataset DATASET --out runs/ist \\
      --vgg-weights vgg16-397923af.pth
CPU recipe (no pretrained weights; docs/generator.md, "CPU recipe"):
  python3 scripts/ist_gan/train.py --recipe scripts/ist_gan/recipes/cpu_small.yaml \\
      --dataset DATASET --out runs/cpu
A recipe is a YAML map of option names (as on the command line, without the
dashes; - or _) to values: it sets the defaults, flags given still win.
Resume after an interruption: add --resume (continues from OUT/latest.pt,
mid-epoch included, with the same numbers as an uninterrupted run).
Writes OUT/options.json, OUT/losses.csv (one row per iteration),
OUT/validation.csv (one row per validated epoch, with --val-split),
OUT/latest.pt (every epoch and at the end) and OUT/epoch_NNNN.pt every
--save-every epochs."""

import argparse
import csv
import json
import os
import random
import sys
import time

import numpy as np
import torch
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import model as ist  # noqa: E402
import perceptual  # noqa: E402
import val_metrics  # noqa: E402
from dataset import PairDataset, read_bgr, read_mask  # noqa: E402

LOSS_FIELDS = ["epoch", "iteration", "G_GAN", "G_FM", "G_VGG", "G_L1", "G_GRAD", "G_total", "D_real",
               "D_fake", "lr", "seconds"]
VAL_FIELDS = ["epoch", "iteration", "split", "pairs", "reference", "generated_psnr", "ipm_psnr",
              "generated_marking_recall", "ipm_marking_recall", "generated_marking_precision",
              "ipm_marking_precision", "seconds"]


def load_recipe(path, parser):
    """The recipe's keys as parser defaults (dest -> value), checked against
    the parser's options: unknown keys, wrong types and bad choices refused."""
    try:
        with open(path, "r", encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as e:
        parser.error(f"--recipe {path}: {e}")
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        parser.error(f"--recipe {path}: not a YAML map of option: value")
    actions = {a.dest: a for a in parser._actions if a.dest not in ("help", "recipe")}  # noqa: SLF001
    out = {}
    for key, value in doc.items():
        dest = str(key).replace("-", "_")
        action = actions.get(dest)
        if action is None:
            parser.error(f"--recipe {path}: unknown option '{key}'")
        if isinstance(action, argparse._StoreTrueAction):  # noqa: SLF001
            if not isinstance(value, bool):
                parser.error(f"--recipe {path}: '{key}' must be true or false")
        elif value is not None and action.type is not None:
            if isinstance(value, bool) or isinstance(value, (list, dict)):
                parser.error(f"--recipe {path}: '{key}': bad value {value!r}")
            try:
                value = action.type(value)
            except (TypeError, ValueError):
                parser.error(f"--recipe {path}: '{key}': bad value {value!r}")
        if action.choices is not None and value not in action.choices:
            parser.error(f"--recipe {path}: '{key}' must be one of {list(action.choices)}")
        out[dest] = value
    return out


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recipe", help="YAML file of option defaults (scripts/ist_gan/recipes/)")
    p.add_argument("--dataset", required=True, help="dataset root with dataset.yaml and train_A/...")
    p.add_argument("--out", required=True, help="checkpoint/log directory")
    p.add_argument("--split", default="train")
    p.add_argument("--epochs", type=int, default=200, help="total epochs (default 200)")
    p.add_argument("--decay-epochs", type=int, default=100,
                   help="last epochs with linearly decaying lr (default 100, pix2pixHD)")
    p.add_argument("--max-iters", type=int, default=0, help="stop after this many iterations (0 = no limit)")
    p.add_argument("--max-minutes", type=float, default=0.0,
                   help="training time budget in minutes, counted over resumes (0 = none): stops "
                        "after the iteration that reaches it and checkpoints")
    p.add_argument("--batch-size", type=int, default=1)
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--beta1", type=float, default=0.5)
    p.add_argument("--beta2", type=float, default=0.999)
    p.add_argument("--ngf", type=int, default=32, help="generator base width; bottleneck = ngf * 2^n_downsample")
    p.add_argument("--n-downsample", type=int, default=4)
    p.add_argument("--n-blocks", type=int, default=6, help="STRes blocks in the bottleneck")
    p.add_argument("--image-skip", action="store_true",
                   help="output = the input warped by the whole homography chain + the decoder's "
                        "residual (zero at start): training starts at the IPM")
    p.add_argument("--loc-channels", type=int, default=32, help="width of each localisation net")
    p.add_argument("--ndf", type=int, default=64)
    p.add_argument("--num-d", type=int, default=3, help="multi-scale discriminators")
    p.add_argument("--d-layers", type=int, default=3, help="strided layers per discriminator")
    p.add_argument("--d-condition", choices=["none", "ipm"], default="none",
                   help="feed the homography IPM to the discriminators beside the BEV")
    p.add_argument("--fm-layers", type=int, default=4, help="l_D: discriminator layers in feature matching")
    p.add_argument("--lambda-fm", type=float, default=5.0)
    p.add_argument("--vgg-layers", type=int, default=4, help="l_P: VGG16 layers in the perceptual loss")
    p.add_argument("--lambda-vgg", type=float, default=2.0, help="0 = no perceptual loss (no VGG needed)")
    p.add_argument("--lambda-l1", type=float, default=0.0,
                   help="masked L1 pixel loss on the label's coverage (default 0, pix2pixHD has none)")
    p.add_argument("--lambda-grad", type=float, default=0.0,
                   help="masked L1 loss of the image gradients on the label's coverage (default 0)")
    p.add_argument("--vgg-weights", help="torchvision VGG16 state dict (vgg16-397923af.pth)")
    p.add_argument("--untrained-vgg", action="store_true",
                   help="use randomly initialised VGG features (tests only)")
    p.add_argument("--percep-net",
                   help="in-house perceptual network (scripts/ist_gan/perceptual.py) in place of VGG16: "
                        "its feature maps, weight --lambda-vgg, logged as G_VGG")
    p.add_argument("--no-mask", action="store_true",
                   help="ignore the label's coverage mask (by default uncovered cells are blanked "
                        "before D/VGG and weigh 0 in the pixel losses)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto", help="auto|cpu|cuda|cuda:N")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads", type=int, default=0, help="torch CPU threads (0 = torch's default)")
    p.add_argument("--cache-data", action="store_true", help="decode the training pairs once, keep them in memory")
    p.add_argument("--val-split", default="", help="split validated after every --val-every epochs "
                                                    "(validation.csv; empty = none)")
    p.add_argument("--val-max", type=int, default=16, help="validate on the first N pairs of --val-split")
    p.add_argument("--val-every", type=int, default=1, help="epochs between validations")
    p.add_argument("--paint-threshold", type=int, default=170, help="validation paint detector (as bipm eval)")
    p.add_argument("--paint-contrast", type=int, default=25)
    p.add_argument("--save-every", type=int, default=10, help="epochs between numbered checkpoints")
    p.add_argument("--resume", action="store_true")
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--recipe")
    known, _ = pre.parse_known_args(argv)
    if known.recipe:
        defaults = load_recipe(known.recipe, p)
        p.set_defaults(**defaults)
        for action in p._actions:  # noqa: SLF001
            if action.dest in defaults:
                action.required = False
    a = p.parse_args(argv)
    if a.lambda_vgg > 0 and not (a.vgg_weights or a.untrained_vgg or a.percep_net):
        p.error("--vgg-weights FILE or --percep-net FILE is required (no download here) unless "
                "--lambda-vgg 0; --untrained-vgg only for tests")
    if a.percep_net and (a.vgg_weights or a.untrained_vgg):
        p.error("--percep-net replaces VGG16: give it without --vgg-weights / --untrained-vgg")
    for name in ("vgg_weights", "percep_net"):
        path = getattr(a, name)
        if path and not os.path.isfile(path):
            p.error(f"--{name.replace('_', '-')} {path}: no such file")
    if a.fm_layers > a.d_layers + 1:
        p.error("--fm-layers exceeds the discriminator's feature layers (d_layers + 1)")
    for name in ("lambda_vgg", "lambda_l1", "lambda_grad", "lambda_fm", "max_minutes"):
        if getattr(a, name) < 0:
            p.error(f"--{name.replace('_', '-')} must be >= 0")
    for name in ("epochs", "batch_size", "ngf", "n_blocks", "num_d", "fm_layers", "vgg_layers", "val_max",
                 "val_every"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if not 0 <= a.decay_epochs <= a.epochs:
        p.error("--decay-epochs must be in [0, epochs]")
    return a


def seed_everything(seed):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)


def build(args, spec, device):
    gen = ist.ISTGenerator(spec.front_w, spec.front_h, spec.bev_cols, spec.bev_rows, spec.bev_from_front,
                           ngf=args.ngf, n_downsample=args.n_downsample, n_blocks=args.n_blocks,
                           loc_channels=args.loc_channels, image_skip=args.image_skip).to(device)
    d_in = 6 if args.d_condition == "ipm" else 3
    disc = ist.MultiscaleDiscriminator(d_in, args.ndf, args.d_layers, args.num_d).to(device)
    if args.lambda_vgg == 0:
        return gen, disc, None
    if args.percep_net:
        return gen, disc, perceptual.load(args.percep_net, device)
    vgg = ist.VGG16Features(args.vgg_layers)
    if args.vgg_weights:
        vgg.load_torchvision(args.vgg_weights)
    vgg = vgg.to(device).eval()
    for prm in vgg.parameters():
        prm.requires_grad_(False)
    return gen, disc, vgg


def lr_at(args, epoch):
    start_decay = args.epochs - args.decay_epochs
    if args.decay_epochs == 0 or epoch < start_decay:
        return args.lr
    return args.lr * (1.0 - (epoch - start_decay) / float(args.decay_epochs + 1))


class EpochOrder(torch.utils.data.Sampler):
    """The shuffled order of one epoch, a function of (seed, epoch) alone,
    starting at sample `start`: a resumed epoch continues where it stopped."""

    def __init__(self, size, seed, epoch, start=0):
        super().__init__(None)
        self.size, self.seed, self.epoch, self.start = size, seed, epoch, start

    def order(self):
        g = torch.Generator().manual_seed(self.seed * 1000003 + self.epoch)
        return torch.randperm(self.size, generator=g).tolist()

    def __iter__(self):
        return iter(self.order()[self.start:])

    def __len__(self):
        return max(0, self.size - self.start)


class CachedPairs(torch.utils.data.Dataset):
    """Every item of a dataset, decoded once."""

    def __init__(self, data):
        self.spec = data.spec
        self.items = [data[i] for i in range(len(data))]

    def __len__(self):
        return len(self.items)

    def __getitem__(self, index):
        return self.items[index]


def save_checkpoint(path, gen, disc, opt_g, opt_d, epoch, batch, iteration, seconds, args):
    """epoch, batch: the next batch to train (batch `batch` of epoch `epoch`)."""
    state = {"generator": gen.state_dict(), "discriminator": disc.state_dict(),
             "opt_g": opt_g.state_dict(), "opt_d": opt_d.state_dict(), "next_epoch": epoch,
             "next_batch": batch, "iteration": iteration, "train_seconds": seconds,
             "generator_config": gen.config, "options": vars(args), "torch_rng": torch.get_rng_state()}
    tmp = path + ".tmp"
    torch.save(state, tmp)
    os.replace(tmp, path)


def open_csv(path, fields, append):
    new = not (append and os.path.isfile(path))
    f = open(path, "w" if new else "a", newline="", encoding="utf-8")  # noqa: SIM115
    writer = csv.DictWriter(f, fieldnames=fields)
    if new:
        writer.writeheader()
    return f, writer


def fmt(v):
    return "" if v is None or not np.isfinite(v) else f"{v:.6f}"


def validate(gen, data, args, device):
    """Mean PSNR (vs ground truth where <split>_gt/ exists, else vs the label)
    and pooled marking recall/precision (with <split>_gtmark/) of the
    generator and the IPM on the first --val-max pairs."""
    s = data.spec
    n = min(args.val_max, len(data))
    ref_name = "gt" if os.path.isdir(os.path.join(data.root, f"{data.split}_gt")) else "label"
    has_mark = ref_name == "gt" and os.path.isdir(os.path.join(data.root, f"{data.split}_gtmark"))
    psnr_gen, psnr_ipm = [], []
    marks = {"generated": val_metrics.MarkingCounter(), "ipm": val_metrics.MarkingCounter()}
    gen.eval()
    with torch.no_grad():
        for index in range(n):
            item = data[index]
            fake = val_metrics.to_u8(gen(item["A"][None].to(device))[0])
            ipm = val_metrics.to_u8(item["ipm"])
            mask = item["mask"][0].numpy()
            if ref_name == "gt":
                path = os.path.join(data.root, f"{data.split}_gt", item["id"] + ".png")
                ref = val_metrics.to_u8(read_bgr(path, s.bev_cols, s.bev_rows))
            else:
                ref = val_metrics.to_u8(item["B"])
            psnr_gen.append(val_metrics.psnr(fake, ref, mask))
            psnr_ipm.append(val_metrics.psnr(ipm, ref, mask))
            if has_mark:
                path = os.path.join(data.root, f"{data.split}_gtmark", item["id"] + ".png")
                gtmark = read_mask(path, s.bev_cols, s.bev_rows)[0].numpy()
                region = val_metrics.common_region(mask, ipm)
                marks["generated"].add(fake, region, gtmark)
                marks["ipm"].add(ipm, region, gtmark)
    gen.train()

    def mean(values):
        values = [v for v in values if np.isfinite(v)]
        return float(np.mean(values)) if values else float("nan")

    row = {"pairs": n, "reference": ref_name, "generated_psnr": mean(psnr_gen), "ipm_psnr": mean(psnr_ipm)}
    for kind, c in marks.items():
        row[f"{kind}_marking_recall"] = c.recall() if has_mark else None
        row[f"{kind}_marking_precision"] = c.precision() if has_mark else None
    return row


def train(args):
    seed_everything(args.seed)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device == "auto":
        device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    else:
        device = torch.device(args.device)
    data = PairDataset(args.dataset, args.split)
    val_data = PairDataset(args.dataset, args.val_split) if args.val_split else None
    gen, disc, vgg = build(args, data.spec, device)
    if args.cache_data:
        data = CachedPairs(data)
    opt_g = torch.optim.Adam(gen.parameters(), lr=args.lr, betas=(args.beta1, args.beta2))
    opt_d = torch.optim.Adam(disc.parameters(), lr=args.lr, betas=(args.beta1, args.beta2))
    os.makedirs(args.out, exist_ok=True)
    latest = os.path.join(args.out, "latest.pt")
    start_epoch, start_batch, iteration, seconds_before = 0, 0, 0, 0.0
    if args.resume:
        if not os.path.isfile(latest):
            raise SystemExit(f"--resume: {latest} does not exist")
        state = torch.load(latest, map_location=device)
        gen.load_state_dict(state["generator"])
        disc.load_state_dict(state["discriminator"])
        opt_g.load_state_dict(state["opt_g"])
        opt_d.load_state_dict(state["opt_d"])
        start_epoch, iteration = state["next_epoch"], state["iteration"]
        start_batch = state.get("next_batch", 0)
        seconds_before = state.get("train_seconds", 0.0)
        torch.set_rng_state(state["torch_rng"])
        print(f"resumed at epoch {start_epoch}, batch {start_batch}, iteration {iteration}")
    with open(os.path.join(args.out, "options.json"), "w", encoding="utf-8") as f:
        json.dump({"options": vars(args), "generator_config": gen.config, "device": str(device),
                   "pairs": len(data), "generator_parameters": ist.count_parameters(gen),
                   "discriminator_parameters": ist.count_parameters(disc),
                   "torch_threads": torch.get_num_threads()}, f, indent=2)
    log_file, log = open_csv(os.path.join(args.out, "losses.csv"), LOSS_FIELDS, args.resume)
    val_file, val_log = (open_csv(os.path.join(args.out, "validation.csv"), VAL_FIELDS, args.resume)
                         if val_data else (None, None))
    print(f"training on {device}: {len(data)} pairs, generator {ist.count_parameters(gen)} parameters, "
          f"{torch.get_num_threads()} threads")
    batches = (len(data) + args.batch_size - 1) // args.batch_size
    t0 = time.time() - seconds_before
    budget = args.max_minutes * 60.0

    def elapsed():
        return time.time() - t0

    def run_validation(epoch):
        row = validate(gen, val_data, args, device)
        row.update(epoch=epoch, iteration=iteration, split=args.val_split, seconds=f"{elapsed():.3f}")
        for k in ("generated_psnr", "ipm_psnr", "generated_marking_recall", "ipm_marking_recall",
                  "generated_marking_precision", "ipm_marking_precision"):
            row[k] = fmt(row[k])
        val_log.writerow(row)
        val_file.flush()
        print(f"  validation ({row['pairs']} pairs of {args.val_split}, vs {row['reference']}): PSNR generated "
              f"{row['generated_psnr']} / IPM {row['ipm_psnr']} dB, marking recall generated "
              f"{row['generated_marking_recall']} / IPM {row['ipm_marking_recall']}")

    stop = ""
    epoch = start_epoch
    for epoch in range(start_epoch, args.epochs):
        lr = lr_at(args, epoch)
        for opt in (opt_g, opt_d):
            for group in opt.param_groups:
                group["lr"] = lr
        first = start_batch if epoch == start_epoch else 0
        loader = torch.utils.data.DataLoader(
            data, batch_size=args.batch_size, num_workers=args.workers, drop_last=False,
            sampler=EpochOrder(len(data), args.seed, epoch, first * args.batch_size))
        batch_index = first
        for batch in loader:
            a, b = batch["A"].to(device), batch["B"].to(device)
            mask = torch.ones_like(batch["mask"]) if args.no_mask else batch["mask"]
            mask = mask.to(device)
            fake = gen(a)
            real_m, fake_m = b * mask, fake * mask

            def d_input(img, batch=batch, mask=mask):
                if args.d_condition == "ipm":
                    return torch.cat([img, batch["ipm"].to(device) * mask], 1)
                return img

            # Discriminators.
            pred_fake_d = disc(d_input(fake_m.detach()))
            pred_real = disc(d_input(real_m))
            loss_d_fake = ist.lsgan_loss(pred_fake_d, False)
            loss_d_real = ist.lsgan_loss(pred_real, True)
            opt_d.zero_grad()
            (0.5 * (loss_d_fake + loss_d_real)).backward()
            opt_d.step()
            # Generator.
            pred_fake = disc(d_input(fake_m))
            pred_real = [[f.detach() for f in r] for r in disc(d_input(real_m))]
            loss_gan = ist.lsgan_loss(pred_fake, True)
            loss_fm = ist.feature_matching_loss(pred_fake, pred_real, args.fm_layers) * args.lambda_fm
            zero = torch.zeros((), device=device)
            loss_vgg = ist.vgg_loss(vgg, fake_m, real_m) * args.lambda_vgg if vgg is not None else zero
            loss_l1 = ist.masked_l1_loss(fake, b, mask) * args.lambda_l1 if args.lambda_l1 else zero
            loss_grad = ist.masked_gradient_loss(fake, b, mask) * args.lambda_grad if args.lambda_grad else zero
            loss_g = loss_gan + loss_fm + loss_vgg + loss_l1 + loss_grad
            opt_g.zero_grad()
            loss_g.backward()
            opt_g.step()
            iteration += 1
            batch_index += 1
            log.writerow({"epoch": epoch, "iteration": iteration, "G_GAN": f"{loss_gan.item():.6f}",
                          "G_FM": f"{loss_fm.item():.6f}", "G_VGG": f"{loss_vgg.item():.6f}",
                          "G_L1": f"{loss_l1.item():.6f}", "G_GRAD": f"{loss_grad.item():.6f}",
                          "G_total": f"{loss_g.item():.6f}", "D_real": f"{loss_d_real.item():.6f}",
                          "D_fake": f"{loss_d_fake.item():.6f}", "lr": f"{lr:.8g}",
                          "seconds": f"{elapsed():.3f}"})
            log_file.flush()
            if args.max_iters and iteration >= args.max_iters:
                stop = f"--max-iters {args.max_iters} reached"
            elif budget and elapsed() >= budget:
                stop = f"--max-minutes {args.max_minutes:g} reached"
            if stop:
                break
        epoch_done = batch_index >= batches
        next_epoch, next_batch = (epoch + 1, 0) if epoch_done else (epoch, batch_index)
        save_checkpoint(latest, gen, disc, opt_g, opt_d, next_epoch, next_batch, iteration, elapsed(), args)
        if epoch_done and (epoch + 1) % args.save_every == 0:
            save_checkpoint(os.path.join(args.out, f"epoch_{epoch + 1:04d}.pt"), gen, disc, opt_g, opt_d,
                            next_epoch, 0, iteration, elapsed(), args)
        print(f"epoch {epoch}: {iteration} iterations, {elapsed():.1f} s")
        validated = False
        if val_data and epoch_done and (epoch + 1) % args.val_every == 0:
            run_validation(epoch)
            validated = True
        if stop:
            if val_data and not validated:
                run_validation(epoch)
            print(f"stopped: {stop}; checkpoint {latest} (resume with --resume)")
            break
    log_file.close()
    if val_file:
        val_file.close()
    return latest


def main(argv=None):
    args = parse_args(argv)
    train(args)


if __name__ == "__main__":
    main()
