# What the terrain mapper did with one scan (one message per processed scan).

std_msgs/Header header              # stamp = the scan's stamp, frame_id = "map"
uint32 scan_id                      # scan this refers to
uint32 points_raw                   # points in the scan as received (non-finite ones included), count
uint32 points_filtered              # points kept by the sigma_v filter and inside the map, count
uint32 points_window                # points in the sliding window the model was fitted on, count
uint8 k_global                      # components of the global (BIC-selected) GMM; 0 if no model
uint8 k_final                       # components of the final model (after nested refinement); 0 if no model
bool nested_tried                   # nested refinement was tried (some component met all three conditions)
bool nested_adopted                 # the nested model was adopted (BIC and mean gamma_max both improved)
float64 bic_global                  # BIC of the global model on the window points (dimensionless); 0 if no model
float64 bic_final                   # BIC of the final model on the window points (dimensionless); 0 if no model
float64 gamma_max_mean              # mean of gamma_max over this scan's filtered points, [0, 1]; 0 if none
float64 gamma_max_min               # minimum gamma_max over this scan's filtered points, [0, 1]; 0 if none
float64 gamma_max_max               # maximum gamma_max over this scan's filtered points, [0, 1]; 0 if none
bool gamma_valid                    # the gamma_max_* fields describe this scan (a GMM was fitted and the scan had filtered points)
uint32 cells_updated                # map cells changed by this scan, count
float64 processing_ms               # mapper compute time for this scan, milliseconds (wall clock)
string method                       # gmm | averaging | kmeans
string update_rule                  # replace | fuse
