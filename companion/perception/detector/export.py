"""Export a detector weights file to ONNX for the ONNX Runtime backend (:mod:`onnx_backend`):

    python -m companion.perception.detector.export [--weights W] [--out O] [--opset 17]

The network is exported fused (conv-BN folded), batch 1, at the weights' input size, with its raw head outputs
(decode and NMS stay in Python). Default output: beside the weights, ``detector.pt`` -> ``detector.onnx``. The
file's ``metadata_props`` hold the sha256 of the weights file, so a stale export is refused at load. Needs the
``onnx`` package (``pip install -e '.[export]'``); torch's TorchScript exporter (``dynamo=False``) is used where
this torch has it, else the dynamo exporter (which also needs ``onnxscript``).
"""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path

import torch
from torch import nn

from companion.perception.detector.infer import DEFAULT_WEIGHTS, fuse_conv_bn, load_weights
from companion.perception.detector.onnx_backend import (
    INPUT_NAME, META_FORMAT, META_INPUT_WH, META_SOURCE_SHA256, ONNX_FORMAT, OUTPUT_NAME, onnx_path_for, sha256_file,
)

ONNX_OPSET = 17
DYNAMO_MIN_OPSET = 18  # the dynamo exporter of torch 2.13 writes opset-18 nodes (Split num_outputs) below that


def _torch_export(net: nn.Module, x: torch.Tensor, path: Path, opset: int) -> tuple[str, int]:
    """Write ``net`` to ``path``; returns which exporter did it and the opset written."""
    kw = dict(input_names=[INPUT_NAME], output_names=[OUTPUT_NAME])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notices
        try:
            torch.onnx.export(net, (x,), str(path), dynamo=False, do_constant_folding=True, opset_version=opset, **kw)
            return "torchscript", opset
        except Exception as legacy:  # noqa: BLE001 - gone or broken in this torch: try the dynamo exporter
            try:
                opset = max(opset, DYNAMO_MIN_OPSET)
                prog = torch.onnx.export(net, (x,), dynamo=True, external_data=False, opset_version=opset, **kw)
                prog.save(str(path), external_data=False)
                return "dynamo", opset
            except Exception as dyn:  # noqa: BLE001
                raise RuntimeError(f"ONNX export failed: TorchScript exporter: {legacy}; dynamo exporter: {dyn}") from None


def export_onnx(weights: str | Path = DEFAULT_WEIGHTS, out: str | Path | None = None, opset: int = ONNX_OPSET) -> Path:
    """Export ``weights`` to ONNX at ``out`` (default :func:`onnx_path_for`); returns the path written."""
    try:
        import onnx
    except ImportError:
        raise RuntimeError("ONNX export needs the onnx package: pip install -e '.[export]'") from None
    weights = Path(weights)
    out = Path(out) if out is not None else onnx_path_for(weights)
    model, _classes, (w, h), _meta = load_weights(weights)
    net = fuse_conv_bn(model.eval())
    tmp = out.with_name(out.name + ".tmp")
    try:
        how, opset = _torch_export(net, torch.zeros(1, 3, h, w), tmp, opset)
        proto = onnx.load(str(tmp))
        for k, v in {META_FORMAT: ONNX_FORMAT, META_SOURCE_SHA256: sha256_file(weights), META_INPUT_WH: f"{w}x{h}",
                     "uav.detector.exporter": f"torch {torch.__version__} ({how}), opset {opset}"}.items():
            proto.metadata_props.add(key=k, value=v)
        onnx.checker.check_model(proto)
        onnx.save(proto, str(tmp))
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", default=str(DEFAULT_WEIGHTS), help="torch weights file (default: the shipped one)")
    ap.add_argument("--out", default=None, help="ONNX file (default: beside the weights, .onnx)")
    ap.add_argument("--opset", type=int, default=ONNX_OPSET)
    a = ap.parse_args(argv)
    p = export_onnx(a.weights, a.out, a.opset)
    print(f"{p}: {p.stat().st_size / 1e6:.2f} MB, from {a.weights} (sha256 {sha256_file(a.weights)[:12]}...)")


if __name__ == "__main__":
    main()
