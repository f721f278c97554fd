# bench/missions.py as a campaign: the random multi-leg missions of issue 8, noise-free
# and noisy (`python bench/missions.py 300 --both`), judged by uqh_sitl/evaluation/judge.py.
#   uqh-sitl campaign run bench/specs/missions.yaml --out missions.parquet
#   uqh-sitl campaign report missions.parquet --out missions-report
name: missions
scenarios:
  - {generator: missions}
  - {generator: missions, noisy: true}
seeds: {from: 0, count: 300}
laws: [paper]
