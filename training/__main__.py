"""``python -m training {dataset,train,eval} {detector,apnet} ...``

  dataset detector --out DIR --n N --seed S [--world-set train|novel]   render a randomised YOLO dataset
  train detector --data DIR [--out DIR] [--epochs E] [--batch B] [--seed S] [--device cpu|cuda] [--resume]
                 [--init W --lr LR --full-size]                          (fine-tune from weights W)
  eval detector --data DIR [--weights W] [--split test] [--json] [--png P]
  dataset apnet --out DIR --n-views N --seed S [--detector W]             hover sequences -> crops, dt labels
  train apnet --data DIR [--out DIR] [--epochs E] [--seed S] [--device cpu|cuda]
  eval apnet --data DIR [--weights W] [--json]                            MAE of dt1 on the test split
  eval active --data DIR [--json]                                         paper Fig. 9: standard vs active
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path


def _cmdline() -> str:
    return "python -m training " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def main(argv: list[str] | None = None) -> int:
    """Entry point; a bad dataset, config or weights file prints one line naming the file and returns 2."""
    try:
        return _main(argv)
    except (ValueError, FileNotFoundError) as exc:  # DatasetError, WeightsError, ConfigError are ValueErrors
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    p = argparse.ArgumentParser(prog="python -m training", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=["dataset", "train", "eval"])
    p.add_argument("what", choices=["detector", "apnet", "active"])
    p.add_argument("--out", type=Path)
    p.add_argument("--data", type=Path)
    p.add_argument("--n", type=int, default=1000, help="images (dataset detector)")
    p.add_argument("--n-views", type=int, default=40, help="hover viewpoints (dataset apnet)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--world-set", choices=["train", "novel"], default="train", help="novel: dimensions/colours/light never in training")
    p.add_argument("--epochs", type=int)
    p.add_argument("--batch", type=int)
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--init", type=Path, help="train detector: start from these weights (fine-tuning), fresh schedule")
    p.add_argument("--lr", type=float, help="override train.lr / apnet.lr")
    p.add_argument("--full-size", action="store_true", help="train detector on the whole input every epoch (no windows)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--weights", type=Path)
    p.add_argument("--detector", type=Path, help="detector weights for apnet data (default: shipped)")
    p.add_argument("--split", default="test")
    p.add_argument("--json", action="store_true")
    p.add_argument("--png", type=Path)
    p.add_argument("--config", default="default", help="configs/detector/<name>.yaml")
    a = p.parse_args(argv)
    from configs.detector import load_detector_config

    cfg = load_detector_config(a.config)
    if a.lr is not None:
        cfg.train.lr = a.lr
        cfg.apnet.lr = a.lr
    if a.full_size:
        cfg.train.crop = None
    if a.action == "dataset":
        if a.out is None:
            p.error("--out is required")
        if a.what == "detector":
            from training.detector_dataset import generate_detector_dataset

            info = generate_detector_dataset(a.out, a.n, a.seed, cfg, world_set=a.world_set)
        elif a.what == "apnet":
            from training.apnet_data import generate_apnet_dataset

            info = generate_apnet_dataset(a.out, a.n_views, a.seed, cfg, detector=a.detector, world_set=a.world_set)
        else:
            p.error("dataset active: not a dataset (use 'eval active')")
        print(json.dumps(info, indent=1))
        return 0
    if a.data is None:
        p.error("--data is required")
    if a.action == "train":
        if a.what == "detector":
            from training.detector_train import train_detector

            r = train_detector(a.data, a.out or Path("runs/detector"), cfg, a.epochs, a.batch, a.seed, a.device, a.resume, a.threads,
                               _cmdline(), init=a.init)
            print(json.dumps(r["meta"], indent=1))
        elif a.what == "apnet":
            from training.apnet_train import train_apnet

            r = train_apnet(a.data, a.out or Path("runs/apnet"), cfg, a.epochs, a.batch, a.seed, a.device, a.threads, _cmdline())
            print(json.dumps(r, indent=1))
        else:
            p.error("train active: nothing to train (use 'train apnet')")
        return 0
    if a.what == "detector":
        from training.detector_eval import eval_detector, format_table

        rep = eval_detector(a.data, a.weights, a.split, a.png, a.config)
        print(json.dumps(rep) if a.json else format_table(rep))
    elif a.what == "apnet":
        from training.apnet_train import eval_apnet

        rep = eval_apnet(a.data, a.weights, a.split)
        print(json.dumps(rep) if a.json else "\n".join(f"{k}: {v}" for k, v in rep.items()))
    else:
        from training.active_eval import eval_active

        rep = eval_active(a.data, a.weights, a.detector, cfg)
        print(json.dumps(rep) if a.json else json.dumps(rep, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
