# A geo-referenced, layered elevation grid (the map or a region of it). Mirrors
# grid_map_msgs/GridMap's layout: layer names plus one row-major float32 array per layer.
# Cells are posts of a geographic grid: cell (r, c) is centred on
#   latitude  = north_latitude_deg - r * post_spacing_lat_deg
#   longitude = west_longitude_deg + c * post_spacing_lon_deg
# and (row_offset, col_offset) place this region inside the full map.

std_msgs/Header header              # stamp = time of the latest update included, frame_id = "map"
string crs_wkt                      # CRS of the post grid as WKT (normally EPSG:4326 geographic)
uint32 epsg                         # EPSG code of the CRS if it has one (4326), else 0
float64[6] geo_transform            # rasterio/GDAL affine (a, b, c, d, e, f) of the region's pixel-is-area cells, CRS units (deg)
float64 north_latitude_deg          # latitude of the centre of row 0 of this region, deg
float64 west_longitude_deg          # longitude of the centre of column 0 of this region, deg
float64 post_spacing_lat_deg        # spacing between rows, deg (1/3600 for DTED Level 2)
float64 post_spacing_lon_deg        # spacing between columns, deg
uint32 rows                         # rows of this region
uint32 cols                         # columns of this region
uint32 row_offset                   # row of this region's row 0 in the full map
uint32 col_offset                   # column of this region's column 0 in the full map
uint32 full_rows                    # rows of the full map
uint32 full_cols                    # columns of the full map
float64 map_origin_latitude_deg     # origin of the map frame (aeqd projection centre), deg
float64 map_origin_longitude_deg    # origin of the map frame (aeqd projection centre), deg
string[] layers                     # layer names, e.g. elevation, variance, update_count, last_update_scan
# One array per name in layers, same order. Row-major (row 0 = north), layout.dim[0] = {label "rows",
# size rows, stride rows*cols}, layout.dim[1] = {label "cols", size cols, stride cols}. NaN = no data.
# Units: elevation metres above MSL; variance square metres; update_count count;
# last_update_scan scan id (-1 = never updated).
std_msgs/Float32MultiArray[] data
