"""ActivePerceptionNet: the paper's layout, crop geometry, peak labelling (known answers), weights checks, and
the shipped network's MAE on a fixed held-out set."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from companion.perception.active_perception_net import (
    DEFAULT_APNET_WEIGHTS, ActivePerception, ActivePerceptionNet, crop_box, load_apnet, save_apnet,
)
from companion.perception.rotor_timing import fold_profile, peak_phase, time_to_peak
from training.apnet_data import analyse_series

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "apnet_heldout.npz"


def test_layout_is_the_papers():
    net = ActivePerceptionNet()
    convs = [m for m in net.features if isinstance(m, nn.Conv2d)]
    assert len(convs) == 6
    seq = list(net.features)
    for i, m in enumerate(seq):
        if isinstance(m, nn.Conv2d):
            assert isinstance(seq[i + 1], nn.ReLU)  # each conv2d followed by ReLU
    fcs = [m for m in net.head if isinstance(m, nn.Linear)]
    assert len(fcs) == 3 and fcs[-1].out_features == 1
    head = list(net.head)
    assert isinstance(head[head.index(fcs[0]) + 1], nn.ReLU) and isinstance(head[head.index(fcs[1]) + 1], nn.ReLU)
    assert head[-1] is fcs[-1]  # linear output
    y = net(torch.rand(5, 3, 32, 32))
    assert y.shape == (5,)


def test_crop_box_known_answer():
    img = np.zeros((480, 640, 3), np.uint8)
    img[100:200, 300:340] = (255, 0, 0)
    c = crop_box(img, 320, 150, 40, 100)  # exactly the red box
    assert c.shape == (32, 32, 3) and c[..., 0].min() == 255 and c[..., 1].max() == 0
    edge = crop_box(img, 5, 5, 40, 40)  # partly outside: zeros there, no exception
    assert edge.shape == (32, 32, 3)


def test_peak_labelling_recovers_a_known_peak():
    omega = 2 * math.pi * 12 / 60  # 12 rpm
    t = np.arange(0, 6, 0.08)
    psi = 0.3 + omega * t
    phi0 = math.radians(70)  # confidence peaks when psi mod 120 deg = 70 deg
    conf = 0.94 + 0.03 * np.cos(3 * (psi - phi0))
    prof = fold_profile(psi, conf)
    assert abs(peak_phase(prof) - phi0) < math.radians(3)
    info = analyse_series(conf, psi, omega)
    assert info["peak_to_trough"] == pytest.approx(0.06, abs=0.01)
    assert info["raw_peak_spacing_s"] == pytest.approx(info["blade_period_s"], rel=0.05)
    dt = time_to_peak(psi, phi0, omega)
    # at a peak the time to the next one is 0 (or a full period); just before, it is small and positive
    tb = 2 * math.pi / 3 / omega
    assert np.all((dt >= 0) & (dt < tb))
    k = int(np.argmin(np.abs(np.mod(psi - phi0 + 1e-9, 2 * math.pi / 3))))
    assert min(dt[k], tb - dt[k]) < 0.1
    # following dt seconds from any frame lands on the peak phase
    psi_next = psi + omega * dt
    assert np.allclose(np.mod(psi_next - phi0 + 0.01, 2 * math.pi / 3), 0.01, atol=1e-6)


def test_weights_checks(tmp_path):
    net = ActivePerceptionNet()
    p = tmp_path / "a.pt"
    save_apnet(p, net, {"max_dt_s": 2.0})
    n2, meta = load_apnet(p)
    x = torch.rand(2, 3, 32, 32)
    assert torch.allclose(n2(x), net.eval()(x)) and meta["max_dt_s"] == 2.0
    torch.save({"format": "uav-yolo-detector/1"}, tmp_path / "det.pt")
    with pytest.raises(ValueError, match="det.pt: not ActivePerceptionNet weights"):
        load_apnet(tmp_path / "det.pt")
    ck = torch.load(p, weights_only=True)
    ck["width"] = 16
    torch.save(ck, tmp_path / "w16.pt")
    with pytest.raises(ValueError, match="w16.pt: weights do not fit"):
        load_apnet(tmp_path / "w16.pt")


def test_shipped_apnet_mae_on_fixed_heldout_set():
    z = np.load(FIXTURE)
    card = json.loads((DEFAULT_APNET_WEIGHTS.parent / "apnet_figures.json").read_text())
    ap = ActivePerception.load()
    pred = ap.predict_crops(z["crops"])
    mae = float(np.mean(np.abs(pred - z["dt_s"])))
    # the documented held-out MAE (MODEL_CARD.md / apnet_figures.json), with a small margin for BLAS differences
    assert mae <= card["fixture_mae_s"] + 0.01, mae
    assert np.all((pred >= 0) & (pred <= ap.max_dt_s))
    # NB: the shipped network does not beat "always the training mean" on held-out viewpoints
    # (card["fixture_mae_predict_mean_s"]); see MODEL_CARD.md. This test guards the documented figure only.
