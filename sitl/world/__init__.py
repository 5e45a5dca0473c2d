"""The simulated world's geometry, built from ``configs/worlds/*.yaml``.

- :mod:`sitl.world.mesh`: triangle-soup meshes and primitives;
- :mod:`sitl.world.turbine`, :mod:`sitl.world.lattice`, :mod:`sitl.world.conductors`,
  :mod:`sitl.world.distractors`: the objects;
- :mod:`sitl.world.ground`: the procedural ground texture;
- :mod:`sitl.world.scene`: the whole world as instances with ids, static meshes and rotor model matrices.
"""
