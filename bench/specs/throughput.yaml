# The throughput and engine bench's spec (bench/campaign_engines.py): 40 random fields.
name: throughput
scenarios:
  - {generator: fields, duration: 60}
seeds: {from: 0, count: 40}
laws: [paper]
