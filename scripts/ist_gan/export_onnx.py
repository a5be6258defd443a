#!/usr/bin/env python3
"""Exports a trained IST generator to ONNX for `bipm eval`.

Example:
  python3 scripts/ist_gan/export_onnx.py --checkpoint runs/ist/latest.pt --out ist.onnx

Each spatial transformer becomes ONE custom node bipm::SpatialTransform
(semantics: docs/generator.md); everything else is plain ONNX that OpenCV
4.6 imports. Writes OUT and OUT.yaml (the sidecar `bipm eval` validates
against dataset.yaml), then checks the graph: onnx.checker and the list of
op types (no GridSample, no MatMul)."""

import argparse
import collections
import os
import sys

import torch
import yaml

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import model as ist  # noqa: E402

ALLOWED_OPS = {"Conv", "ConvTranspose", "InstanceNormalization", "Relu", "Pad", "Tanh", "Add",
               "GlobalAveragePool", "Flatten", "Gemm", "Constant", "Identity",
               "bipm::SpatialTransform"}
OPSET = 13
FORMAT_VERSION = 1


def generator_from_config(cfg):
    return ist.ISTGenerator(cfg["front_w"], cfg["front_h"], cfg["bev_cols"], cfg["bev_rows"],
                            cfg["bev_from_front"], ngf=cfg["ngf"], n_downsample=cfg["n_downsample"],
                            n_blocks=cfg["n_blocks"], loc_channels=cfg["loc_channels"],
                            input_nc=cfg["input_nc"], output_nc=cfg["output_nc"],
                            image_skip=cfg.get("image_skip", False))


def load_generator(checkpoint):
    state = torch.load(checkpoint, map_location="cpu")
    gen = generator_from_config(state["generator_config"])
    gen.load_state_dict(state["generator"])
    return gen.eval()


def op_types(onnx_model):
    counts = collections.Counter()
    for node in onnx_model.graph.node:
        counts[(node.domain + "::" if node.domain else "") + node.op_type] += 1
    return counts


def fold_constant_identities(onnx_model):
    """torch 1.13 deduplicates equal parameters into Identity(initializer)
    nodes, which OpenCV 4.6 cannot import: give each output its own copy."""
    import onnx  # noqa: WPS433

    graph = onnx_model.graph
    inits = {t.name: t for t in graph.initializer}
    keep = []
    for node in graph.node:
        if node.op_type == "Identity" and node.input[0] in inits:
            copy = onnx.TensorProto()
            copy.CopyFrom(inits[node.input[0]])
            copy.name = node.output[0]
            graph.initializer.append(copy)
            inits[copy.name] = copy
        else:
            keep.append(node)
    del graph.node[:]
    graph.node.extend(keep)
    return onnx_model


def export(gen, out_path):
    import onnx  # noqa: WPS433 (optional dependency, only for export)

    cfg = gen.config
    dummy = torch.zeros(1, cfg["input_nc"], cfg["front_h"], cfg["front_w"])
    gen = gen.eval()
    with torch.no_grad():
        torch.onnx.export(gen, dummy, out_path, input_names=["front"], output_names=["bev"],
                          opset_version=OPSET, do_constant_folding=True,
                          custom_opsets={"bipm": 1}, training=torch.onnx.TrainingMode.EVAL)
    m = fold_constant_identities(onnx.load(out_path))
    onnx.save(m, out_path)
    onnx.checker.check_model(m)
    counts = op_types(m)
    bad = sorted(set(counts) - ALLOWED_OPS)
    if bad:
        raise RuntimeError(f"{out_path}: unexpected ONNX ops {bad} (OpenCV 4.6 cannot import them)")
    expected = cfg["n_blocks"] + (1 if cfg.get("image_skip") else 0)  # the skip's warp
    if counts["bipm::SpatialTransform"] != expected:
        raise RuntimeError(f"{out_path}: {counts['bipm::SpatialTransform']} SpatialTransform nodes, "
                           f"expected {expected}")
    sidecar = {
        "format_version": FORMAT_VERSION,
        "input": {"name": "front", "width": cfg["front_w"], "height": cfg["front_h"], "channels": 3},
        "output": {"name": "bev", "cols": cfg["bev_cols"], "rows": cfg["bev_rows"], "channels": 3},
        "pixel_format": "BGR, value = pixel / 127.5 - 1 (output: pixel = (value + 1) * 127.5)",
        "bev_from_front": cfg["bev_from_front"],
        "generator_config": cfg,
        "op_types": dict(sorted(counts.items())),
    }
    with open(out_path + ".yaml", "w", encoding="utf-8") as f:
        yaml.safe_dump(sidecar, f, sort_keys=False)
    return counts


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="train.py checkpoint (latest.pt)")
    p.add_argument("--out", required=True, help="output .onnx path")
    a = p.parse_args(argv)
    counts = export(load_generator(a.checkpoint), a.out)
    for op, n in sorted(counts.items()):
        print(f"{op}: {n}")
    print(f"wrote {a.out} and {a.out}.yaml")


if __name__ == "__main__":
    main()
