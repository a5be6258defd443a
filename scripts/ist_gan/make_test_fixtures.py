#!/usr/bin/env python3
"""Writes the PyTorch reference fixtures the C++ tests compare against
(tests/infer). Usage: make_test_fixtures.py OUT_DIR

OUT_DIR/
  st_case<k>.onnx          one bipm::SpatialTransform node (inputs x, pert)
  st_case<k>_{x,pert,out}.pb   TensorProto inputs and the PyTorch output
  gen_random.onnx (+.yaml) a tiny randomly initialised generator
  gen_random_{in,out}.pb   its input and PyTorch output
  dataset/                 a tiny synthetic dataset (synthetic.py)
  run/                     a few training iterations on it (train.py)
  trained.onnx (+.yaml)    the exported trained generator
  trained_{in,out}.pb      one test image through it in PyTorch
  OK                       written last, when everything succeeded
Exits 77 (CTest: skipped) when torch or onnx is missing."""

import os
import sys

try:
    import numpy as np
    import onnx
    from onnx import helper, numpy_helper, TensorProto
    import torch
except ImportError as e:  # the C++ tests skip when OUT_DIR/OK is missing
    print(f"SKIP: python3 lacks torch/onnx/numpy ({e}); PyTorch-vs-C++ tests will be skipped")
    sys.exit(77)

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import model as ist  # noqa: E402
import synthetic  # noqa: E402
import train  # noqa: E402
import export_onnx  # noqa: E402
from dataset import PairDataset  # noqa: E402


def save_tensor(path, array):
    with open(path, "wb") as f:
        f.write(numpy_helper.from_array(np.ascontiguousarray(array, dtype=np.float32)).SerializeToString())


def st_case(out, k, n, c, h, w, out_h, out_w, ref, pert_scale, rng):
    x = rng.standard_normal((n, c, h, w)).astype(np.float32)
    pert = (np.eye(3).flatten()[None] + pert_scale * rng.standard_normal((n, 9))).astype(np.float32)
    ref = np.asarray(ref, dtype=np.float32).reshape(3, 3)
    y = ist.spatial_transform(torch.from_numpy(x), torch.from_numpy(pert), torch.from_numpy(ref), out_h,
                              out_w).numpy()
    node = helper.make_node("SpatialTransform", ["x", "pert"], ["y"], domain="bipm",
                            ref=[float(v) for v in ref.flatten()], out_h=out_h, out_w=out_w)
    graph = helper.make_graph(
        [node], f"st_case{k}",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, list(x.shape)),
         helper.make_tensor_value_info("pert", TensorProto.FLOAT, list(pert.shape))],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, list(y.shape))])
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13), helper.make_opsetid("bipm", 1)])
    onnx.save(m, os.path.join(out, f"st_case{k}.onnx"))
    save_tensor(os.path.join(out, f"st_case{k}_x.pb"), x)
    save_tensor(os.path.join(out, f"st_case{k}_pert.pb"), pert)
    save_tensor(os.path.join(out, f"st_case{k}_out.pb"), y)


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    ok = os.path.join(out, "OK")
    if os.path.exists(ok):
        os.remove(ok)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    ds_dir = os.path.join(out, "dataset")
    synthetic.write(ds_dir, pairs=3, seed=1)
    spec = PairDataset(ds_dir, "train").spec
    chain = ist.reference_chain(spec.bev_from_front, spec.front_w, spec.front_h, spec.bev_cols,
                                spec.bev_rows, 6)
    full = ist.oriented_sampling_matrix(np.linalg.inv(ist.normalised_bev_from_front(
        spec.bev_from_front, spec.front_w, spec.front_h, spec.bev_cols, spec.bev_rows)))
    # Cases: identity-like, one IST step (down- and up-sampling), the full
    # perspective (with points beyond the horizon), strong random perturbation.
    st_case(out, 0, 1, 5, 9, 11, 9, 11, np.eye(3), 0.0, rng)
    st_case(out, 1, 1, 16, 8, 8, 8, 4, chain[0], 0.05, rng)
    st_case(out, 2, 2, 3, 32, 32, 48, 24, full, 0.02, rng)
    st_case(out, 3, 1, 7, 13, 17, 23, 19, chain[0], 0.3, rng)

    # A tiny random generator, exported and run in PyTorch.
    gen = ist.ISTGenerator(spec.front_w, spec.front_h, spec.bev_cols, spec.bev_rows, spec.bev_from_front,
                           ngf=4, loc_channels=8)
    with torch.no_grad():  # non-identity perturbations, so the loc nets matter
        for block in gen.blocks:
            block.st.fc.weight.normal_(0, 0.05)
    gen.eval()
    export_onnx.export(gen, os.path.join(out, "gen_random.onnx"))
    x = torch.rand(1, 3, spec.front_h, spec.front_w) * 2 - 1
    with torch.no_grad():
        save_tensor(os.path.join(out, "gen_random_in.pb"), x.numpy())
        save_tensor(os.path.join(out, "gen_random_out.pb"), gen(x).numpy())

    # A few training iterations, export, one image through PyTorch.
    run = os.path.join(out, "run")
    train.main(["--dataset", ds_dir, "--out", run, "--ngf", "4", "--loc-channels", "8", "--ndf", "8",
                "--untrained-vgg", "--max-iters", "4", "--workers", "0", "--seed", "3"])
    trained = export_onnx.load_generator(os.path.join(run, "latest.pt"))
    export_onnx.export(trained, os.path.join(out, "trained.onnx"))
    a = PairDataset(ds_dir, "test")[0]["A"][None]
    with torch.no_grad():
        save_tensor(os.path.join(out, "trained_in.pb"), a.numpy())
        save_tensor(os.path.join(out, "trained_out.pb"), trained(a).numpy())
    with open(ok, "w", encoding="utf-8") as f:
        f.write("ok\n")
    print(f"fixtures written to {out}")


if __name__ == "__main__":
    import warnings

    warnings.filterwarnings("ignore")
    main()
