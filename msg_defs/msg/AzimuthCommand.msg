# The azimuth scan limit the controller commands for the scans that follow.

std_msgs/Header header              # stamp = stamp of the stats that caused it, frame_id = "map"
uint32 applies_from_scan            # first scan id this limit applies to
float64 azimuth_limit_deg           # commanded scan limit theta, deg (the pattern looks at 0, -theta, 0, +theta)
string rule                         # the rule that fired: increase | decrease | reset | hold
