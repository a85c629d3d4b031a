# The map cells one scan changed. Cell (row, col) indexes the post grid of ElevationGrid:
# row 0 is the northernmost row of posts, col 0 the westernmost column.

std_msgs/Header header              # stamp = the scan's stamp, frame_id = "map"
uint32 scan_id                      # scan whose points made these updates
uint32[] rows                       # row index of each updated cell (0 = north edge)
uint32[] cols                       # column index of each updated cell (0 = west edge)
float32[] old_elevation_m           # elevation before the update, metres above MSL
float32[] new_elevation_m           # elevation after the update, metres above MSL
float32[] gamma_max                 # max posterior responsibility of the point(s) that justified each update, [0, 1]
