"""The world as render instances: ids, classes, static meshes (NED) and moving rotors (rotor frame).

Instance ids: 1..T for the targets in :attr:`World.targets` order (turbines, then electric towers), then
conductor spans, trees, buildings and markers in file order. Id 0 is ground and sky (no object).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from configs.world import ElectricTower, Turbine, World
from sitl.world import conductors, distractors, lattice, turbine
from sitl.world import mesh as M

TARGET_CLASSES = ("wind_turbine", "electric_tower")


@dataclass
class Instance:
    """One object of the world: ``static`` mesh in NED, ``rotor`` mesh in its rotor frame (turbines only)."""

    id: int
    name: str
    cls: str
    static: M.Mesh
    rotor: M.Mesh | None = None
    source: object | None = None  # the config object (Turbine, ElectricTower, Tree, ...)

    @property
    def is_target(self) -> bool:
        return self.cls in TARGET_CLASSES

    def vertices_ned_m(self, t_s: float) -> np.ndarray:
        """All vertex positions in NED at time ``t_s`` (rotor turned)."""
        pts = [self.static.pos.astype(np.float64)]
        if self.rotor is not None and isinstance(self.source, Turbine):
            Mx = turbine.rotor_model_matrix(self.source, t_s)
            pts.append(self.rotor.pos.astype(np.float64) @ Mx[:3, :3].T + Mx[:3, 3])
        return np.concatenate(pts)


@dataclass
class Scene:
    world: World
    instances: list[Instance] = field(default_factory=list)

    def by_id(self, i: int) -> Instance:
        return self.instances[i - 1]

    @property
    def n_triangles(self) -> int:
        return sum(x.static.n_triangles + (x.rotor.n_triangles if x.rotor is not None else 0)
                   for x in self.instances)


def build_scene(world: World) -> Scene:
    """Generate every object's geometry from the world description."""
    sc = Scene(world)

    def add(name: str, cls: str, static: M.Mesh, rotor: M.Mesh | None = None, source=None) -> None:
        sc.instances.append(Instance(len(sc.instances) + 1, name, cls, static, rotor, source))

    for tgt in world.targets:
        if isinstance(tgt, Turbine):
            add(tgt.name, "wind_turbine", turbine.static_mesh(tgt), turbine.rotor_mesh(tgt), tgt)
        elif isinstance(tgt, ElectricTower):
            add(tgt.name, "electric_tower", lattice.mesh(tgt), None, tgt)
    towers = {t.name: t for t in world.electric_towers}
    for i, span in enumerate(world.conductors):
        add(f"conductors{i}", "conductor", conductors.mesh(span, towers), None, span)
    for tr in world.trees:
        add(tr.name, "tree", distractors.tree_mesh(tr), None, tr)
    for b in world.buildings:
        add(b.name, "building", distractors.building_mesh(b), None, b)
    for m in world.markers:
        add(m.name, "marker", distractors.marker_mesh(m), None, m)
    return sc
