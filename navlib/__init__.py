"""zenav's library layer: geometry, distances to shapes, footprints, occupancy maps and map_server IO,
scenarios, ray casting, the Bullet world.

Imports run one way: ``schemas`` -> ``navlib`` -> ``services`` -> ``zenav`` (tools: launcher, CLI, bench,
emulators). Nothing here imports zenoh, a service or a tool (tests/test_layering.py checks it).
"""
