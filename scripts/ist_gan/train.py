#!/usr/bin/env python3
"""Trains the Incremental Spatial Transformer GAN on a `bipm pairs` dataset.

Example (GPU machine):
  python3 scripts/ist_gan/train.py --dataset DATASET --out runs/ist \\
      --vgg-weights vgg16-397923af.pth
Resume after an interruption: add --resume (continues from OUT/latest.pt).
Writes OUT/options.json, OUT/losses.csv (one row per iteration),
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

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import model as ist  # noqa: E402
from dataset import PairDataset  # noqa: E402

LOSS_FIELDS = ["epoch", "iteration", "G_GAN", "G_FM", "G_VGG", "G_total", "D_real", "D_fake", "lr",
               "seconds"]


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True, help="dataset root with dataset.yaml and train_A/...")
    p.add_argument("--out", required=True, help="checkpoint/log directory")
    p.add_argument("--split", default="train")
    p.add_argument("--epochs", type=int, default=200, help="total epochs (default 200)")
    p.add_argument("--decay-epochs", type=int, default=100,
                   help="last epochs with linearly decaying lr (default 100, pix2pixHD)")
    p.add_argument("--max-iters", type=int, default=0, help="stop after this many iterations (0 = no limit)")
    p.add_argument("--batch-size", type=int, default=1)
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--beta1", type=float, default=0.5)
    p.add_argument("--beta2", type=float, default=0.999)
    p.add_argument("--ngf", type=int, default=32, help="generator base width; bottleneck = ngf * 2^n_downsample")
    p.add_argument("--n-downsample", type=int, default=4)
    p.add_argument("--n-blocks", type=int, default=6, help="STRes blocks in the bottleneck")
    p.add_argument("--loc-channels", type=int, default=32, help="width of each localisation net")
    p.add_argument("--ndf", type=int, default=64)
    p.add_argument("--num-d", type=int, default=3, help="multi-scale discriminators")
    p.add_argument("--d-layers", type=int, default=3, help="strided layers per discriminator")
    p.add_argument("--d-condition", choices=["none", "ipm"], default="none",
                   help="feed the homography IPM to the discriminators beside the BEV")
    p.add_argument("--fm-layers", type=int, default=4, help="l_D: discriminator layers in feature matching")
    p.add_argument("--lambda-fm", type=float, default=5.0)
    p.add_argument("--vgg-layers", type=int, default=4, help="l_P: VGG16 layers in the perceptual loss")
    p.add_argument("--lambda-vgg", type=float, default=2.0)
    p.add_argument("--vgg-weights", help="torchvision VGG16 state dict (vgg16-397923af.pth)")
    p.add_argument("--untrained-vgg", action="store_true",
                   help="use randomly initialised VGG features (tests only)")
    p.add_argument("--no-mask", action="store_true",
                   help="do not blank pixels outside the label's coverage mask before D/VGG")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto", help="auto|cpu|cuda|cuda:N")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--save-every", type=int, default=10, help="epochs between numbered checkpoints")
    p.add_argument("--resume", action="store_true")
    a = p.parse_args(argv)
    if not a.vgg_weights and not a.untrained_vgg:
        p.error("--vgg-weights FILE is required (no download here); --untrained-vgg only for tests")
    if a.vgg_weights and not os.path.isfile(a.vgg_weights):
        p.error(f"--vgg-weights {a.vgg_weights}: no such file")
    if a.fm_layers > a.d_layers + 1:
        p.error("--fm-layers exceeds the discriminator's feature layers (d_layers + 1)")
    for name in ("epochs", "batch_size", "ngf", "n_blocks", "num_d", "fm_layers", "vgg_layers"):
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
                           loc_channels=args.loc_channels).to(device)
    d_in = 6 if args.d_condition == "ipm" else 3
    disc = ist.MultiscaleDiscriminator(d_in, args.ndf, args.d_layers, args.num_d).to(device)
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


def save_checkpoint(path, gen, disc, opt_g, opt_d, epoch, iteration, args):
    state = {"generator": gen.state_dict(), "discriminator": disc.state_dict(),
             "opt_g": opt_g.state_dict(), "opt_d": opt_d.state_dict(), "next_epoch": epoch,
             "iteration": iteration, "generator_config": gen.config, "options": vars(args),
             "torch_rng": torch.get_rng_state()}
    tmp = path + ".tmp"
    torch.save(state, tmp)
    os.replace(tmp, path)


def train(args):
    seed_everything(args.seed)
    if args.device == "auto":
        device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    else:
        device = torch.device(args.device)
    data = PairDataset(args.dataset, args.split)
    gen, disc, vgg = build(args, data.spec, device)
    opt_g = torch.optim.Adam(gen.parameters(), lr=args.lr, betas=(args.beta1, args.beta2))
    opt_d = torch.optim.Adam(disc.parameters(), lr=args.lr, betas=(args.beta1, args.beta2))
    os.makedirs(args.out, exist_ok=True)
    latest = os.path.join(args.out, "latest.pt")
    start_epoch, iteration = 0, 0
    if args.resume:
        if not os.path.isfile(latest):
            raise SystemExit(f"--resume: {latest} does not exist")
        state = torch.load(latest, map_location=device)
        gen.load_state_dict(state["generator"])
        disc.load_state_dict(state["discriminator"])
        opt_g.load_state_dict(state["opt_g"])
        opt_d.load_state_dict(state["opt_d"])
        start_epoch, iteration = state["next_epoch"], state["iteration"]
        torch.set_rng_state(state["torch_rng"])
        print(f"resumed at epoch {start_epoch}, iteration {iteration}")
    with open(os.path.join(args.out, "options.json"), "w", encoding="utf-8") as f:
        json.dump({"options": vars(args), "generator_config": gen.config, "device": str(device),
                   "pairs": len(data)}, f, indent=2)
    loader = torch.utils.data.DataLoader(
        data, batch_size=args.batch_size, shuffle=True, num_workers=args.workers, drop_last=False,
        generator=torch.Generator().manual_seed(args.seed + start_epoch))
    log_path = os.path.join(args.out, "losses.csv")
    new_log = not (args.resume and os.path.isfile(log_path))
    log_file = open(log_path, "w" if new_log else "a", newline="", encoding="utf-8")
    log = csv.DictWriter(log_file, fieldnames=LOSS_FIELDS)
    if new_log:
        log.writeheader()
    print(f"training on {device}: {len(data)} pairs, generator {ist.count_parameters(gen)} parameters")
    t0 = time.time()
    done = False
    epoch = start_epoch
    for epoch in range(start_epoch, args.epochs):
        lr = lr_at(args, epoch)
        for opt in (opt_g, opt_d):
            for group in opt.param_groups:
                group["lr"] = lr
        for batch in loader:
            a, b = batch["A"].to(device), batch["B"].to(device)
            mask = torch.ones_like(batch["mask"]) if args.no_mask else batch["mask"]
            mask = mask.to(device)
            fake = gen(a)
            real_m, fake_m = b * mask, fake * mask

            def d_input(img):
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
            loss_vgg = ist.vgg_loss(vgg, fake_m, real_m) * args.lambda_vgg
            loss_g = loss_gan + loss_fm + loss_vgg
            opt_g.zero_grad()
            loss_g.backward()
            opt_g.step()
            iteration += 1
            log.writerow({"epoch": epoch, "iteration": iteration, "G_GAN": f"{loss_gan.item():.6f}",
                          "G_FM": f"{loss_fm.item():.6f}", "G_VGG": f"{loss_vgg.item():.6f}",
                          "G_total": f"{loss_g.item():.6f}", "D_real": f"{loss_d_real.item():.6f}",
                          "D_fake": f"{loss_d_fake.item():.6f}", "lr": f"{lr:.8g}",
                          "seconds": f"{time.time() - t0:.3f}"})
            log_file.flush()
            if args.max_iters and iteration >= args.max_iters:
                done = True
                break
        finished_epoch = epoch + 1 if not done else epoch
        save_checkpoint(latest, gen, disc, opt_g, opt_d, finished_epoch, iteration, args)
        if not done and (epoch + 1) % args.save_every == 0:
            save_checkpoint(os.path.join(args.out, f"epoch_{epoch + 1:04d}.pt"), gen, disc, opt_g, opt_d,
                            epoch + 1, iteration, args)
        print(f"epoch {epoch}: {iteration} iterations, {time.time() - t0:.1f} s")
        if done:
            break
    log_file.close()
    return latest


def main(argv=None):
    args = parse_args(argv)
    train(args)


if __name__ == "__main__":
    main()
