"""YOLO-style detector (paper eq. 1): model, loss, NMS, inference wrapper."""
