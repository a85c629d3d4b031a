# One radar scan: the terrain points of one look of the phased-array radar (4 Hz).
# Frame: header.frame_id = "map" (REP-103 ENU: x east, y north, z = height above MSL; metres).

std_msgs/Header header              # stamp = scan time (sim time in lockstep), frame_id = "map"
uint32 scan_id                      # 0-based scan counter of the run
float64 azimuth_limit_deg           # commanded azimuth scan limit theta, deg (>0), in force for this scan
float64 look_azimuth_deg            # actual look azimuth of this scan, deg, relative to heading; negative = left
uint8 pattern_step                  # position in the center-left-center-right pattern: 0 center, 1 left, 2 center, 3 right
geometry_msgs/Point platform_position   # platform position in the map frame, metres (z = altitude MSL)
float64 platform_latitude_deg       # platform geodetic latitude, deg (WGS84)
float64 platform_longitude_deg      # platform geodetic longitude, deg (WGS84)
float64 platform_altitude_m         # platform altitude above MSL, metres
float64 heading_deg                 # platform heading, compass deg clockwise from north
# The points: float fields x y z (map frame, metres, z = altitude MSL), sigma_h, sigma_v
# (1-sigma horizontal and vertical uncertainty, metres). header.frame_id = "map".
sensor_msgs/PointCloud2 points
# Which map frame the points were cast in: its origin (the centre of the azimuthal-equidistant projection
# of "map"). A receiver whose own map has another origin refuses the scan (another terrain). Last in the
# message, so the CDR of a scan recorded before these fields existed still reads up to here.
bool map_origin_valid               # the two origin fields are set; false = unknown (then they are 0)
float64 map_origin_latitude_deg     # latitude of the map frame origin, deg (WGS84)
float64 map_origin_longitude_deg    # longitude of the map frame origin, deg (WGS84), in [-180, 180]
