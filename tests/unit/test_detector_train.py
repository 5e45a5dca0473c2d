"""Training smoke test: on a tiny synthetic set, the loss falls and the checkpoints/exported weights load."""

import json

import pytest

from companion.perception.detector.infer import Detector
from training.detector_train import train_detector
from training.synthetic import write_synthetic_dataset
from configs.detector import load_detector_config


@pytest.mark.timeout(240)
def test_loss_falls_and_resume(tmp_path):
    data = write_synthetic_dataset(tmp_path / "syn", 40, seed=5)
    cfg = load_detector_config()
    cfg.train.val_every = 100  # validation only at the end
    cfg.train.crop = None  # whole images: the loss of window and full-size epochs are not on one scale
    logs = []
    r = train_detector(data, tmp_path / "run", cfg, epochs=8, batch=4, seed=0, threads=1, log=logs.append)
    h = r["history"]
    assert len(h) == 8
    first, last = h[0]["loss"], h[-1]["loss"]
    assert last < 0.85 * first, (first, last)
    assert (tmp_path / "run" / "last.pt").is_file() and (tmp_path / "run" / "best.pt").is_file()
    det = Detector.load(tmp_path / "run" / "detector.pt")
    assert det.classes == ["wind_turbine", "electric_tower"] and det.meta["epochs"] == 8
    # resume continues from the checkpoint's epoch, not from scratch
    r2 = train_detector(data, tmp_path / "run", cfg, epochs=9, batch=4, seed=0, resume=True, threads=1,
                      log=logs.append)
    assert [e["epoch"] for e in r2["history"]] == list(range(1, 10))
    assert any("resumed from" in line for line in logs)
    json.dumps(r2["meta"])
