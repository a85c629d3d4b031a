# Geometry of a grid map (ANYbotics/grid_map, ROS 2 branches: the same fields, types and order).

# Cell size, metres per cell (cells are square).
float64 resolution

# Extent of the map along its frame's x axis, metres (rows x resolution).
float64 length_x

# Extent of the map along its frame's y axis, metres (columns x resolution).
float64 length_y

# Pose of the map's centre in the frame of GridMap.header, metres.
geometry_msgs/Pose pose
