#!/usr/bin/env python3
"""Tests of the Python side of the IST generator (run by CTest):
- the M_locref chain: with identity perturbations the six spatial
  transformers alone map the front image onto the homography IPM;
- the matrix root and the reference chain compose to the full homography;
- the loss layer weights, the VGG16 state-dict layout, the training CLI's
  refusal without VGG weights.
Exits 77 (skipped) when torch is missing."""

import os
import subprocess
import sys
import tempfile
import unittest

try:
    import numpy as np
    import torch
except ImportError as e:
    print(f"SKIP: python3 lacks torch/numpy ({e})")
    sys.exit(77)

SRC = os.environ.get("BIPM_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
SCRIPTS = os.path.join(SRC, "scripts", "ist_gan")
sys.path.insert(0, SCRIPTS)
import model as ist  # noqa: E402
import synthetic  # noqa: E402
from dataset import PairDataset  # noqa: E402


class ChainTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        synthetic.write(cls.tmp.name, pairs=2, seed=5, gt=False, splits=("train",))
        cls.data = PairDataset(cls.tmp.name, "train")
        s = cls.data.spec
        cls.gen = ist.ISTGenerator(s.front_w, s.front_h, s.bev_cols, s.bev_rows, s.bev_from_front,
                                   ngf=2, loc_channels=4)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_chain_composes_to_homography(self):
        s = self.data.spec
        total = np.eye(3)
        for ref in self.gen.refs:
            total = total @ ref
        hn = ist.normalised_bev_from_front(s.bev_from_front, s.front_w, s.front_h, s.bev_cols, s.bev_rows)
        expected = ist.oriented_sampling_matrix(np.linalg.inv(hn))
        np.testing.assert_allclose(total, expected, atol=1e-9)
        # Each step is a proper fraction of the view change, not the identity.
        self.assertGreater(np.abs(self.gen.refs[0] - np.eye(3)).max(), 0.05)

    def test_identity_perturbations_at_initialisation(self):
        x = self.data[0]["A"][None]
        feats = self.gen.encoder(x)
        for block in self.gen.blocks:
            pert = block.st.perturbation(feats)
            np.testing.assert_allclose(pert.detach().numpy(), np.eye(3).reshape(1, 9), atol=1e-7)

    def test_spatial_transformers_alone_map_front_to_ipm(self):
        for i in range(len(self.data)):
            item = self.data[i]
            bev = self.gen.transform_image(item["A"][None])[0]
            ipm = item["ipm"]
            valid_bev = (bev != 0).any(0)
            valid_ipm = (ipm > -1 + 1e-3).any(0)  # the IPM is black (-1) where unseen
            iou = (valid_bev & valid_ipm).sum().item() / (valid_bev | valid_ipm).sum().item()
            self.assertGreater(iou, 0.9)
            both = valid_bev & valid_ipm
            a, b = bev[:, both].flatten().numpy(), ipm[:, both].flatten().numpy()
            corr = np.corrcoef(a, b)[0, 1]
            self.assertGreater(corr, 0.6)
            # A wrong chain (e.g. only 5 of the 6 steps) does not overlap as well.
            partial = item["A"][None]
            for block in list(self.gen.blocks)[:5]:
                partial = ist.spatial_transform(partial, torch.eye(3).flatten()[None], block.st.ref,
                                                bev.shape[1], bev.shape[2])
            p = partial[0][:, both].flatten().numpy()
            self.assertLess(np.corrcoef(p, b)[0, 1], corr - 0.1)


class PiecesTest(unittest.TestCase):
    def test_matrix_root(self):
        m = np.array([[1.2, 0.1, 0.05], [0.0, 0.8, -0.2], [0.0, 0.3, 1.1]])
        r = ist.matrix_root(m, 6)
        np.testing.assert_allclose(np.linalg.matrix_power(r, 6), m / np.cbrt(np.linalg.det(m)), atol=1e-9)
        with self.assertRaises(ValueError):
            ist.matrix_root(np.diag([1.0, -1.0, -1.0]) @ np.diag([1.0, 2.0, 0.5]), 6)

    def test_layer_weights(self):
        self.assertEqual(ist.layer_weights(4), [1 / 8, 1 / 4, 1 / 2, 1.0])

    def test_vgg_layout_matches_torchvision_keys(self):
        vgg = ist.VGG16Features(4)
        keys = set("features." + k for k in vgg.features.state_dict())
        self.assertIn("features.0.weight", keys)
        self.assertIn("features.21.weight", keys)  # conv4_3
        self.assertEqual(vgg.taps, [3, 8, 15, 22])
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "vgg.pth")
            full = ist.VGG16Features(5)
            torch.save({"features." + k: v for k, v in full.features.state_dict().items()}, path)
            vgg.load_torchvision(path)
            np.testing.assert_array_equal(vgg.features[21].weight.detach().numpy(),
                                          full.features[21].weight.detach().numpy())
            torch.save({"classifier.0.weight": torch.zeros(1)}, path)
            with self.assertRaises(ValueError):
                vgg.load_torchvision(path)

    def test_training_is_seeded_and_resumable(self):
        import csv

        import train

        with tempfile.TemporaryDirectory() as tmp:
            synthetic.write(os.path.join(tmp, "ds"), pairs=2, seed=2, gt=False, splits=("train",))
            common = ["--dataset", os.path.join(tmp, "ds"), "--ngf", "2", "--loc-channels", "4", "--ndf", "4",
                      "--untrained-vgg", "--workers", "0", "--vgg-layers", "2"]

            def losses(run):
                with open(os.path.join(tmp, run, "losses.csv"), encoding="utf-8") as f:
                    return [(r["iteration"], r["G_total"], r["D_real"]) for r in csv.DictReader(f)]

            train.main(common + ["--out", os.path.join(tmp, "a"), "--max-iters", "3"])
            train.main(common + ["--out", os.path.join(tmp, "b"), "--max-iters", "3"])
            self.assertEqual(losses("a"), losses("b"))  # same seed, same numbers
            self.assertEqual([r[0] for r in losses("a")], ["1", "2", "3"])
            train.main(common + ["--out", os.path.join(tmp, "a"), "--max-iters", "4", "--resume"])
            self.assertEqual([r[0] for r in losses("a")], ["1", "2", "3", "4"])
            state = torch.load(os.path.join(tmp, "a", "latest.pt"))
            self.assertEqual(state["iteration"], 4)

    def test_train_refuses_without_vgg_weights(self):
        r = subprocess.run([sys.executable, os.path.join(SCRIPTS, "train.py"), "--dataset", "x", "--out", "y"],
                           capture_output=True, text=True, check=False)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("--vgg-weights", r.stderr)


if __name__ == "__main__":
    unittest.main()
