# The paper's rough-terrain scenario (its Gangwon runs: Tables 5, 6 and 9, and the real-terrain row of
# Tables 7-8), on the bundled real DEM sample:jacksboro (Cumberland Mountains, Tennessee; median Eq. 8
# roughness 53 m: class "rough", like Gangwon). Terrain, flight and changes are those of config/demo.yaml:
# the track (heading 45 deg) crosses the three changes 5.0, 7.0 and 9.0 km after the start, so the radar's
# useful points (sigma_v < 17 m, ~1.5-5 km ahead inside the +-(1 deg + theta) fan) sweep over all three
# during the 100 scans (6.25 km flown). The experiments override radar.uncertainty, mapper.* and
# controller.policy per case in code (terrain_mapping/experiments/); each run's resolved parameters are
# written beside its metrics.json.
name: rough-jacksboro
terrain:
  source: sample:jacksboro
  changes:
    - {type: mound, lat: 36.2519, lon: -84.3205, radius_m: 200, height_m: 25}
    - {type: block, lat: 36.2646, lon: -84.3048, width_m: 60, length_m: 120, height_m: 15, yaw_deg: 45}
    - {type: mound, lat: 36.2773, lon: -84.2890, radius_m: 150, height_m: -20}
flight:
  start: {lat: 36.22, lon: -84.36}
  heading_deg: 45
  speed_mps: 250
  altitude_m: 1500        # 520-1070 m above the terrain along the track
radar: {uncertainty: true}
mapper: {method: gmm, update_rule: replace}
scans: 100
seed: 0
