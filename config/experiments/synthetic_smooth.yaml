# Synthetic smooth terrain (terrain_mapping.domain.terrain_sources.synthetic_terrain; the paper's
# Yeonggwang-Gimje class) for Tables 7-8 and Fig. 11. The synthetic DEMs span
# 35.865-36.135 N, 127.83-128.17 E (~30 x 30 km of 1" posts around 36 N 128 E). The flight starts
# ~7 km south-west of the centre and flies heading 40 deg towards it; the 100 scans (6.25 km) stay
# well inside the DEM, and the radar's useful points (~1.5-5 km ahead) reach ~11 km along the track.
# The three changes sit ON the track, 5.0, 7.0 and 9.0 km after the start (the same layout as the
# Jacksboro scenario), where the narrow beam fan (+-(1 deg + theta)) sweeps over them.
# terrain.seed is the terrain realisation; the experiments set it to the run seed (3 terrains per class).
# agl_m: 700 m above the terrain under the start (constant altitude afterwards), so the radar geometry is
# the same for every class and seed.
name: synthetic-smooth
terrain:
  source: synthetic:smooth
  seed: 0
  changes:
    - {type: mound, lat: 35.98451, lon: 127.99064, radius_m: 200, height_m: 25}
    - {type: block, lat: 35.99832, lon: 128.00490, width_m: 60, length_m: 120, height_m: 15, yaw_deg: 40}
    - {type: mound, lat: 36.01212, lon: 128.01917, radius_m: 150, height_m: -20}
flight:
  start: {lat: 35.95, lon: 127.955}
  heading_deg: 40
  speed_mps: 250
  agl_m: 700
radar: {uncertainty: true}
mapper: {method: gmm, update_rule: replace}
scans: 100
seed: 0
