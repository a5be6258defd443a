#!/usr/bin/env python3
"""Tests of the CPU recipe's training pieces (issue 18): recipe parsing, the
masked pixel losses, the CSV logs and curves, the time budget and an exact
resume. Tiny models on scripts/ist_gan/synthetic.py data; well under a minute.
Exits 77 (skipped) without torch."""

import csv
import os
import sys
import tempfile
import unittest

try:
    import numpy as np
    import torch
except ImportError:
    print("torch/numpy not available: skipped")
    sys.exit(77)

SOURCE = os.environ.get("BIPM_SOURCE_DIR", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
SCRIPTS = os.path.join(SOURCE, "scripts", "ist_gan")
sys.path.insert(0, SCRIPTS)
import model as ist  # noqa: E402
import perceptual  # noqa: E402
import plot_curves  # noqa: E402
import synthetic  # noqa: E402
import train  # noqa: E402
import val_metrics  # noqa: E402

TINY = ["--ngf", "2", "--loc-channels", "4", "--ndf", "4", "--num-d", "2", "--workers", "0", "--threads", "1",
        "--lambda-vgg", "0", "--lambda-l1", "10", "--lambda-grad", "5"]


def read_rows(path):
    with open(path, encoding="utf-8") as f:
        return list(csv.DictReader(f))


class RecipeTest(unittest.TestCase):
    def test_recipe_sets_defaults_and_flags_override(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "r.yaml")
            with open(path, "w", encoding="utf-8") as f:
                f.write("ngf: 3\nlambda-vgg: 0\nno_mask: true\nmax_minutes: 2\nd_condition: ipm\n"
                        "dataset: /data/x\n")
            a = train.parse_args(["--recipe", path, "--out", "o", "--ngf", "5"])
            self.assertEqual(a.ngf, 5)  # the flag wins
            self.assertEqual(a.lambda_vgg, 0.0)
            self.assertTrue(a.no_mask)
            self.assertEqual(a.max_minutes, 2.0)
            self.assertEqual(a.d_condition, "ipm")
            self.assertEqual(a.dataset, "/data/x")  # required option given by the recipe
            self.assertEqual(a.num_d, 3)  # untouched default
            for bad in ("colour: red\n", "ngf: many\n", "no_mask: 1\n", "d_condition: both\n", "- 1\n"):
                with open(path, "w", encoding="utf-8") as f:
                    f.write(bad)
                with self.assertRaises(SystemExit, msg=bad):
                    train.parse_args(["--recipe", path, "--dataset", "d", "--out", "o"])

    def test_shipped_cpu_recipe(self):
        path = os.path.join(SCRIPTS, "recipes", "cpu_small.yaml")
        a = train.parse_args(["--recipe", path, "--dataset", "d", "--out", "o"])
        self.assertEqual((a.num_d, a.fm_layers, a.lambda_vgg), (3, 4, 0.0))
        self.assertGreater(a.lambda_l1, 0)
        self.assertGreater(a.lambda_grad, 0)
        self.assertFalse(a.no_mask)
        self.assertEqual(a.max_minutes, 40.0)
        self.assertTrue(a.image_skip)
        self.assertEqual(a.n_downsample, 2)
        self.assertIsNone(a.vgg_weights)  # no pretrained weights needed

    def test_vgg_weights_still_required_with_a_perceptual_loss(self):
        with self.assertRaises(SystemExit):
            train.parse_args(["--dataset", "d", "--out", "o", "--lambda-vgg", "1"])


class MaskedLossTest(unittest.TestCase):
    def setUp(self):
        g = torch.Generator().manual_seed(1)
        self.fake = torch.rand(2, 3, 6, 5, generator=g) * 2 - 1
        self.real = torch.rand(2, 3, 6, 5, generator=g) * 2 - 1
        self.mask = (torch.rand(2, 1, 6, 5, generator=g) > 0.4).float()

    def test_uncovered_cells_change_nothing(self):
        other = self.fake.clone()
        outside = (self.mask == 0).expand_as(other)
        other[outside] = 5.0
        for loss in (ist.masked_l1_loss, ist.masked_gradient_loss):
            self.assertAlmostEqual(loss(self.fake, self.real, self.mask).item(),
                                   loss(other, self.real, self.mask).item(), places=6)
            fake = self.fake.clone().requires_grad_(True)
            loss(fake, self.real, self.mask).backward()
            self.assertEqual(float(fake.grad[outside].abs().max()), 0.0)

    def test_values_by_hand(self):
        fake = torch.zeros(1, 1, 2, 2)
        real = torch.tensor([[[[1.0, 3.0], [0.0, 8.0]]]])
        mask = torch.tensor([[[[1.0, 1.0], [1.0, 0.0]]]])
        self.assertAlmostEqual(ist.masked_l1_loss(fake, real, mask).item(), (1 + 3 + 0) / 3.0, places=6)
        # covered differences: top row dx (3 - 1 = 2) and left column dy (0 - 1 = -1)
        self.assertAlmostEqual(ist.masked_gradient_loss(fake, real, mask).item(), (2 + 1) / 2.0, places=6)
        self.assertEqual(ist.masked_l1_loss(fake, real, torch.zeros_like(mask)).item(), 0.0)

    def test_validation_psnr_matches_the_definition(self):
        a = np.full((4, 2, 3), 100, np.uint8)
        b = a.copy()
        b[:2] = 110
        mask = np.ones((4, 2), np.uint8)
        mask[0, 0] = 0
        b[0, 0] = 255
        self.assertAlmostEqual(val_metrics.psnr(a, b, mask), 10 * np.log10(255.0 ** 2 * 7 / (3 * 100)), places=9)


class TrainingTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.ds = os.path.join(cls.tmp.name, "ds")
        synthetic.write(cls.ds, pairs=3, seed=4, gt=True, splits=("train", "test"))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def run_dir(self, name):
        return os.path.join(self.tmp.name, name)

    def test_logs_validation_and_curves(self):
        out = self.run_dir("logs")
        train.main(["--dataset", self.ds, "--out", out, "--epochs", "2", "--decay-epochs", "1",
                    "--val-split", "test", "--val-max", "2", "--cache-data"] + TINY)
        losses = read_rows(os.path.join(out, "losses.csv"))
        self.assertEqual([r["iteration"] for r in losses], [str(i) for i in range(1, 7)])
        self.assertGreater(float(losses[0]["G_L1"]), 0)
        self.assertGreater(float(losses[0]["G_GRAD"]), 0)
        self.assertEqual(float(losses[0]["G_VGG"]), 0)
        val = read_rows(os.path.join(out, "validation.csv"))
        self.assertEqual([r["epoch"] for r in val], ["0", "1"])
        self.assertEqual(val[0]["reference"], "gt")
        for key in ("generated_psnr", "ipm_psnr", "generated_marking_recall", "ipm_marking_recall"):
            self.assertTrue(np.isfinite(float(val[1][key])), key)
        page = plot_curves.write(out, os.path.join(out, "curves"))
        with open(page, encoding="utf-8") as f:
            text = f.read()
        self.assertEqual(text.count("<svg"), 3)  # losses, validation PSNR, validation recall
        self.assertIn("<polyline", text)

    def test_time_budget_stops_and_checkpoints(self):
        out = self.run_dir("budget")
        train.main(["--dataset", self.ds, "--out", out, "--epochs", "50", "--decay-epochs", "0", "--max-minutes", "1e-6"] + TINY)
        state = torch.load(os.path.join(out, "latest.pt"))
        self.assertEqual(state["iteration"], 1)
        self.assertEqual((state["next_epoch"], state["next_batch"]), (0, 1))

    def test_resume_mid_epoch_gives_the_uninterrupted_result(self):
        common = ["--dataset", self.ds, "--epochs", "3", "--decay-epochs", "1", "--seed", "7"] + TINY
        whole, parts = self.run_dir("whole"), self.run_dir("parts")
        train.main(common + ["--out", whole])
        train.main(common + ["--out", parts, "--max-iters", "4"])  # stops in epoch 1, batch 1
        state = torch.load(os.path.join(parts, "latest.pt"))
        self.assertEqual((state["next_epoch"], state["next_batch"], state["iteration"]), (1, 1, 4))
        train.main(common + ["--out", parts, "--resume"])

        def numbers(run):
            return [{k: v for k, v in r.items() if k != "seconds"}
                    for r in read_rows(os.path.join(run, "losses.csv"))]

        self.assertEqual(len(numbers(whole)), 9)
        self.assertEqual(numbers(parts), numbers(whole))
        a = torch.load(os.path.join(whole, "latest.pt"))["generator"]
        b = torch.load(os.path.join(parts, "latest.pt"))["generator"]
        for key in a:
            self.assertTrue(torch.equal(a[key], b[key]), key)


class PerceptualNetTest(unittest.TestCase):
    """The in-house stand-in for VGG16: a paint finder trained on the
    synthetic ground truth, whose features feed the perceptual loss."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.ds = os.path.join(cls.tmp.name, "ds")
        synthetic.write(cls.ds, pairs=3, seed=5, gt=True, splits=("train", "test"))
        cls.net_path = os.path.join(cls.tmp.name, "percep.pt")
        cls.args = perceptual.parse_args(["--dataset", cls.ds, "--out", cls.net_path, "--epochs", "30",
                                          "--width", "6", "--batch-size", "2", "--lr", "3e-3", "--threads", "1"])
        cls.net, _ = perceptual.train(cls.args)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_it_learns_to_find_the_paint(self):
        images, targets = perceptual.read_split(self.ds, "train")
        self.assertEqual(len(images), 6)  # each pair as masked label and as ground truth
        self.assertGreater(float(targets.sum()), 0)
        torch.manual_seed(0)
        _, _, f1_untrained = perceptual.paint_scores(perceptual.PaintFeatures(6), images, targets)
        _, _, f1 = perceptual.paint_scores(perceptual.load(self.net_path), images, targets)
        self.assertGreater(f1, 0.9)
        self.assertGreater(f1, f1_untrained + 0.3)

    def test_load_refuses_other_files_and_freezes(self):
        net = perceptual.load(self.net_path)
        self.assertFalse(any(p.requires_grad for p in net.parameters()))
        other = os.path.join(self.tmp.name, "other.pt")
        torch.save({"generator": {}}, other)
        with self.assertRaises(ValueError):
            perceptual.load(other)

    def test_training_uses_it_as_the_perceptual_term(self):
        out = os.path.join(self.tmp.name, "run")
        tiny = [v if v != "0" or TINY[i - 1] != "--lambda-vgg" else "1" for i, v in enumerate(TINY)]
        train.main(["--dataset", self.ds, "--out", out, "--epochs", "1", "--decay-epochs", "0",
                    "--percep-net", self.net_path] + tiny)
        losses = read_rows(os.path.join(out, "losses.csv"))
        self.assertEqual(len(losses), 3)
        self.assertGreater(float(losses[0]["G_VGG"]), 0)

    def test_options_are_checked(self):
        base = ["--dataset", self.ds, "--out", "o", "--lambda-vgg", "1"]
        self.assertEqual(train.parse_args(base + ["--percep-net", self.net_path]).percep_net, self.net_path)
        for bad in (["--percep-net", self.net_path + ".missing"],
                    ["--percep-net", self.net_path, "--untrained-vgg"]):
            with self.assertRaises(SystemExit, msg=bad):
                train.parse_args(base + bad)


class ImageSkipTest(unittest.TestCase):
    """--image-skip: the output starts as the input warped by the whole
    homography chain (one warp, the IPM at the BEV size) and learns from there."""

    def make(self):
        torch.manual_seed(3)
        hom = np.array([[0.5, 0.1, 3.0], [0.0, 0.4, 1.0], [0.0, 0.002, 1.0]])
        return ist.ISTGenerator(32, 32, 16, 32, hom, ngf=2, n_downsample=2, n_blocks=3, loc_channels=4,
                                image_skip=True)

    def test_starts_at_the_one_step_warp_of_the_input(self):
        gen = self.make()
        x = torch.rand(1, 3, 32, 32) * 2 - 1
        full = torch.as_tensor(np.linalg.multi_dot(gen.refs), dtype=torch.float32)
        warped = ist.spatial_transform(x, torch.eye(3).reshape(1, 9), full, 32, 16)
        self.assertGreater(float(warped.abs().sum()), 1.0)  # the warp sees the input
        self.assertTrue(torch.allclose(gen(x), warped, atol=1e-6))

    def test_the_residual_learns_and_the_warp_stays_fixed(self):
        gen = self.make()
        x = torch.rand(1, 3, 32, 32) * 2 - 1
        target = torch.full((1, 3, 32, 16), 0.5)
        opt = torch.optim.Adam([p for p in gen.parameters() if p.requires_grad], lr=3e-3)
        skip_before = [p.clone() for p in gen.skip.parameters()]
        before = float((gen(x) - target).abs().mean())
        for _ in range(30):
            opt.zero_grad()
            (gen(x) - target).abs().mean().backward()
            opt.step()
        self.assertLess(float((gen(x) - target).abs().mean()), 0.8 * before)
        for a, b in zip(skip_before, gen.skip.parameters()):
            self.assertTrue(torch.equal(a, b))


if __name__ == "__main__":
    unittest.main()
