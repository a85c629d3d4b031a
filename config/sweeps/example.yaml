# An example sweep: the paper's rule `replace` against our `fuse`, with and without the radar's errors,
# over 4 seeds: 2 x 2 x 4 = 16 closed-loop runs of the small Jacksboro scenario.
#
#   terrain-mapping sweep config/sweeps/example.yaml --out out/sweep            # local, one worker per CPU
#   terrain-mapping sweep config/sweeps/example.yaml --out out/sweep --workers 2
#   terrain-mapping sweep config/sweeps/example.yaml --out out/sweep --scheduler tcp://HOST:8786
#
# Run the same command again to resume: runs whose metrics.json exists with an unchanged scenario are
# skipped. Outputs: out/sweep/summary.md, results.csv, runs/<run-id>/{metrics.json,scenario.yaml,run.json}.
name: rules-by-seed
base: test_small.yaml            # a path, or a file name in config/ (as for `terrain-mapping run --config`)
set:                             # --set-style overrides applied to every run
  scans: 24
axes:                            # --set-style keys; the runs are the cartesian product (last varies fastest)
  mapper.update_rule: [replace, fuse]
  radar.uncertainty: [true, false]
  seed: {range: [0, 4]}          # 0, 1, 2, 3; `seed` also reseeds the radar and the mapper
  # More axes, for instance:
  # terrain.source: [sample:jacksboro, my_tile.dt2]   # DEMs of the same area, readable by every worker
  # base: [experiments/rough_jacksboro.yaml, experiments/synthetic_rough.yaml]   # instead of `base:`
  #                                                 # above: other areas, each with its own flight
  # mapper: [{update_rule: fuse, prior_sigma_m: 2.0}, {update_rule: fuse, prior_sigma_m: 0.5}]
  # flight.start.lat: [36.22, 36.23]
