"""Wire formats and the Zenoh session both the SITL and the companion import; the companion never imports `sitl`."""
