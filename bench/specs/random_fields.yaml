# bench/random_fields.py as a campaign: the paper's single-leg random obstacle fields
# (`python bench/random_fields.py 200`), one flight per seed, with the noise seed = the
# field seed, as the bench flies them.
name: random-fields
scenarios:
  - {generator: fields, duration: 90}
seeds: {from: 0, count: 200}
laws: [paper]
