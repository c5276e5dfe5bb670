# Per-wheel set-points, arrays in the fixed wheel order fl, fr, rl, rr (indices below).
# steer_angle [rad]: steering joint angle, positive turns the wheel to the left (about base_link z);
#                    always within that wheel's end-stops from the rover description.
# wheel_rate [rad/s]: wheel spin rate about its axle, positive drives the wheel forward at steer 0.
# Joint names: steer_fl .. steer_rr and wheel_fl .. wheel_rr.

uint8 FL=0
uint8 FR=1
uint8 RL=2
uint8 RR=3

std_msgs/Header header       # stamp of the solve; frame_id base_link
float64[4] steer_angle
float64[4] wheel_rate
