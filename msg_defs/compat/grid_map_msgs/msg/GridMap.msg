# A multi-layered 2.5-D grid map (ANYbotics/grid_map, ROS 2 branches: the same fields, types and order).

# Stamp and frame of the map.
std_msgs/Header header

# Resolution, extent and centre pose of the map.
GridMapInfo info

# Layer names, one per entry of data.
string[] layers

# Layers that must all be valid (finite) for a cell to count as valid (optional).
string[] basic_layers

# One array per layer. grid_map stores them column-major: layout.dim[0] is "column_index", dim[1]
# "row_index"; cell (0, 0) is the corner at maximum x and maximum y of the map.
std_msgs/Float32MultiArray[] data

# Circular-buffer start index along the rows (0 for an unwrapped map).
uint16 outer_start_index

# Circular-buffer start index along the columns (0 for an unwrapped map).
uint16 inner_start_index
