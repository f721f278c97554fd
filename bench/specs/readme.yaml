# The README's campaign: two guidance laws at three safety margins over 15 random
# multi-leg missions (90 runs).
name: margins
scenarios: [{generator: missions}]
seeds: {from: 0, count: 15}
laws: [paper, l1]
params:
  AVD_MARGIN: [4, 5, 6]
