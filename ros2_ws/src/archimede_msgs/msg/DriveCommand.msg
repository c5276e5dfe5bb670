# A body-velocity command interpreted in a named driving mode.
# The twist is in base_link (REP 103: x forward, y left, z up), SI units:
#   twist.linear.x  [m/s]   forward velocity of the base_link origin
#   twist.linear.y  [m/s]   leftward velocity of the base_link origin
#   twist.angular.z [rad/s] yaw rate, positive counter-clockwise seen from above
# Components a mode cannot realise (e.g. linear.y in CAR_LIKE) are reported, not silently dropped.

uint8 CAR_LIKE=0             # rear wheels straight, ICR on the rear axle line
uint8 SYMMETRIC_ACKERMANN=1  # front and rear steer opposite, ICR on the lateral line through the centre
uint8 GENERAL_ACKERMANN=2    # full vx, vy, wz: ICR anywhere the steering limits allow
uint8 PARALLEL=3             # crab: all wheels at one angle, no rotation
uint8 LATERAL=4              # wheels at 90 degrees, pure sideways motion
uint8 IN_PLACE=5             # rotation about the centre
uint8 OUTER_ACKERMANN=6      # front axle steers, ICR on the rear axle line offset outward (authors' library)
uint8 INNER_ACKERMANN=7      # rear axle steers, ICR on the front axle line (authors' library)

std_msgs/Header header       # stamp of the command; frame_id base_link
uint8 mode
geometry_msgs/Twist twist
