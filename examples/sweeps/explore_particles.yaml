# pslam sweep examples/sweeps/explore_particles.yaml [--workers 2 | --ray auto]
#
# Both frontier explorers on the office and three generated offices, two episode seeds, at three
# particle counts: 2 × 4 × 2 × 3 = 48 exploration episodes, one cell each. Results stream into
# out/sweeps/explore-particles/results.jsonl; table.md and plot.png (travel to 85 % combined
# coverage against the particle count) are written at the end. Run it again to resume.
task: explore
out: out/sweeps/explore-particles
axes:
  explorer: [frontier, prediction-aware]
  world: [office, gen:0-2]          # gen:A-B: generated offices by generator seed
  seed: [0, 1]                      # episode seeds (a list, or A-B)
  particles: [10, 30, 60]
set:
  max_steps: 4000
  predictor.chain: true             # a PredictorConfig override for every cell
  env.predict_every: 10             # an explore-env config override
plot: {x: particles, y: travel_to_85_combined_m}
