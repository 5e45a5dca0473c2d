"""The SITL camera: offscreen renderer (RGB, metric depth, instance mask), labels, truth, Zenoh publisher.

- :mod:`sitl.camera.pinhole`: the camera model (eq. 4) shared by renderer, labels and tests;
- :mod:`sitl.camera.renderer`: :class:`~sitl.camera.renderer.Renderer` (moderngl on EGL);
- :mod:`sitl.camera.labels`: boxes, truncation/occlusion flags, top points, blade phase;
- :mod:`sitl.camera.randomize`: randomised worlds, poses and camera effects for training data;
- :mod:`sitl.camera.truth`, :mod:`sitl.camera.publisher`: truth messages, and the publication of frames (wire
  format: :mod:`configs.wire.camera`) and truth on Zenoh;
- :mod:`sitl.camera.snapshot`: ``python -m sitl snapshot``.
"""
