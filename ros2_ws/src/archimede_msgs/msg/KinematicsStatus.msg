# What the kinematics did with the last command.

uint8 LIMIT_NONE=0
uint8 LIMIT_STEER_LOWER=1    # a wheel's lower steering end-stop bound the solution
uint8 LIMIT_STEER_UPPER=2    # a wheel's upper steering end-stop bound the solution
uint8 LIMIT_WHEEL_RATE=3     # the drive motors' rate limit scaled all four wheels
uint8 LIMIT_STEER_RATE=4     # wheels slowed while the steer motors reach their angles
uint8 LIMIT_MODE=5           # a component the mode cannot realise was dropped

std_msgs/Header header
uint8 mode                   # DriveCommand mode constant in force
bool feasible                # the command was realised as asked
bool modified                # the realised motion differs from the command
string limiting_wheel        # fl, fr, rl, rr, or empty
uint8 limit                  # LIMIT_* constant
string reason                # human-readable explanation, empty when feasible and unmodified
bool icr_at_infinity         # true for a pure translation
float64[2] icr               # instantaneous centre of rotation (x, y) [m] in base_link
geometry_msgs/Twist realised # body twist actually commanded (base_link, SI)
