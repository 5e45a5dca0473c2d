"""The companion's edges: camera sources, Zenoh publishing, flight records, and the hand-over to the bridge."""
