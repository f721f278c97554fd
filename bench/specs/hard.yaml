# The harder missions of issue 13 (per-waypoint altitudes and speeds, walls, passages,
# wind), noise-free and noisy: the fleet figures of bench/missions.py --family hard as a
# campaign (uqh-sitl campaign run bench/specs/hard.yaml --out hard.parquet).
name: hard
scenarios:
  - {generator: hard}
  - {generator: hard, noisy: true}
seeds: {from: 0, count: 1000}
laws: [paper]
