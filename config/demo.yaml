# The demo (terrain-mapping demo / make demo): the closed loop over the Jacksboro DEM (Cumberland
# Mountains, Tennessee), with three changes to the terrain along the flight path that the preloaded map
# does not know about. 100 scans = 25 s of flight at 4 Hz.
name: demo-jacksboro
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
  altitude_m: 1500
radar: {uncertainty: true}
mapper: {method: gmm, update_rule: replace}
scans: 100
seed: 0
