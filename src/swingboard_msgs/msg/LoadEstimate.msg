# Online patient-load identification (recursive least squares) published by the controller.
std_msgs/Header header

bool enabled                       # estimate used in the feed-forward
bool excited                       # recent data were rich enough to update the estimate
float64 mass                       # kg, patient load mass at the board
float64 mass_stddev                # kg
float64 com_distance               # m, load centre of mass from D along the rocker
float64 com_distance_stddev        # m
float64 residual_rms               # N*m, torque residual of the fit
