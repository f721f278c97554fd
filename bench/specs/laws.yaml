# The three guidance laws over the paper scenarios and 50 random missions, at three
# safety margins: a comparison a user would run (success rate vs AVD_MARGIN per law).
name: laws
scenarios: [paper-1, paper-2-noisy, {generator: missions}]
seeds: {from: 0, count: 50}
laws: [paper, proportional, l1]
params:
  AVD_MARGIN: [4, 5, 6]
