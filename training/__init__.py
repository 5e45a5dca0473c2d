"""Dataset generation, training and evaluation of the detector and of ActivePerceptionNet: ``python -m training``.

It renders its data with the SITL's camera (``sitl.camera``), so it lives beside the flight package, not in it:
``companion`` never imports it (nor the simulator); the weights it writes go to ``companion/perception/weights/``.
"""
