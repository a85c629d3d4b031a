rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    layout: one process
    scenario: "name: test-small\nterrain:\n  source: sample:jacksboro\n  truth_spacing_m:
      20\n  changes:\n  - type: mound\n    lat: 36.242\n    lon: -84.333\n    radius_m:
      250\n    height_m: 30\nflight:\n  start:\n    lat: 36.22\n    lon: -84.36\n\
      \  heading_deg: 45\n  speed_mps: 250\n  altitude_m: 1500\nradar:\n  n_depression:
      96\n  depression_min_deg: 1.0\n  depression_max_deg: 25.0\n  n_azimuth_beams:
      5\n  beam_width_deg: 2.0\n  range_max_m: 20000.0\n  sigma_range_m: 7.5\n  sigma_az_deg:
      0.2\n  sigma_el_deg: 0.2\n  uncertainty: true\n  scan_period_s: 0.25\n  initial_limit_deg:
      1.0\n  max_limit_deg: 4.0\n  seed: 0\nmapper:\n  method: gmm\n  update_rule:
      replace\n  sigma_v_max: 17.0\n  window_scans: 12\n  k_min: 2\n  k_max: 5\n \
      \ tol: 0.0001\n  max_iter: 100\n  reg_covar: 1.0e-06\n  tau_alt: 3.0\n  tau_gamma:
      0.8\n  nested: true\n  nested_sigma_z_min: 10.0\n  nested_rho_min: 0.25\n  nested_n_min:
      40\n  nested_sub_min_points: 20\n  nested_bic_improvement: 10.0\n  min_fit_points:
      20\n  max_window_points: 20000\n  warm_start: true\n  cold_start_every: 12\n\
      \  kmeans_k: 3\n  prior_sigma_m: 2.0\n  fuse_change_k: 3.0\n  fuse_min_reset_points:
      2\n  fuse_slope_correction: true\n  z_min_m: -500.0\n  z_max_m: 9000.0\n  seed:
      0\ncontroller:\n  scan_period_s: 0.25\n  scans_per_cycle: 4\n  initial_limit_deg:
      1.0\n  min_limit_deg: 1.0\n  max_limit_deg: 4.0\n  step_deg: 1.0\n  increase_resp:
      0.85\n  increase_cycles: 3\n  increase_min_cells: 40\n  decrease_resp: 0.7\n\
      \  decrease_cycles: 2\n  reset_after_s: 3.0\n  policy: responsibility\n  count_cycles:
      3\n  count_min_cells: 40\nscans: 24\nseed: 0\nmode: lockstep\nrealtime_duration_s:
      0.0\n"
  duration:
    nanoseconds: 242502385
  files:
  - duration:
      nanoseconds: 242502385
    message_count: 146
    path: bag.mcap
    starting_time:
      nanoseconds_since_epoch: 1797191555683018934
  message_count: 146
  relative_file_paths:
  - bag.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797191555683018934
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 24
    topic_metadata:
      name: /radar/scan
      offered_qos_profiles: []
      serialization_format: cdr
      type: terrain_mapping_msgs/msg/RadarScan
      type_description_hash: 
        RIHS01_17a912dfd0eaa298abc23b32e29c66ab9a1eadb8f1e97a02e44716458294da45
  - message_count: 24
    topic_metadata:
      name: /radar/points
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/PointCloud2
      type_description_hash: 
        RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5
  - message_count: 24
    topic_metadata:
      name: /terrain/stats
      offered_qos_profiles: []
      serialization_format: cdr
      type: terrain_mapping_msgs/msg/MapperStats
      type_description_hash: 
        RIHS01_8015e4e9bf0ecd4648e6edfccae91f00e33cc5084d2b1b3fb6c06dfbd0b76faf
  - message_count: 24
    topic_metadata:
      name: /terrain/grid_updates
      offered_qos_profiles: []
      serialization_format: cdr
      type: terrain_mapping_msgs/msg/GridUpdate
      type_description_hash: 
        RIHS01_e46e132cf160d9c12d0c92fe1f67438740553c05a0b889f5e8a5d1d298855c42
  - message_count: 2
    topic_metadata:
      name: /terrain/elevation
      offered_qos_profiles: []
      serialization_format: cdr
      type: terrain_mapping_msgs/msg/ElevationGrid
      type_description_hash: 
        RIHS01_2561f7f7d371e86f7927c27ef3485f36319ea3315767e7706266d7667967d513
  - message_count: 24
    topic_metadata:
      name: /scan_controller/command
      offered_qos_profiles: []
      serialization_format: cdr
      type: terrain_mapping_msgs/msg/AzimuthCommand
      type_description_hash: 
        RIHS01_bc4cedca68d1af6f6ee9b8c38508c38ee59c47839a510e6d8344281e112e0b1f
  - message_count: 24
    topic_metadata:
      name: /clock
      offered_qos_profiles: []
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  version: 9
