# Archimede rover description: the single source of truth for the stack.
#
# Every number the stack uses about the rover lives here. Units are SI (m, kg, s, rad, N, N m)
# unless a key's name says otherwise. Sources:
#   [T1]  Caruso et al., "Design and multi-body dynamic analysis of the Archimede space
#         exploration rover", Acta Astronautica 194 (2022), Table 1.
#   [AS]  the first author's public Kane simulator configuration (rover-multibody-simulator,
#         data/config/config.ini): the geometry, inertias and centre-of-mass offsets Table 1
#         leaves out.
#   [KL]  the authors' kinematics library (rover4ws-kinematics): steering end-stops.
#   [XM]  ROBOTIS XM430-W350 e-manual.
#   [X5]  ROBOTIS XM540-W270 e-manual.
# Wheel names: fl (front left), fr (front right), rl (rear left), rr (rear right).
# Axes of the body data (inertias, centre-of-mass offsets, wheel offset): as measured for the
# authors' simulator, x to the rover's right, y forward, z up (docs/sim-model.md draws them);
# the stack's interfaces use REP 103 (x forward, y left, z up).
schema_version: 1
name: archimede

geometry:
  wheelbase: 0.720          # m, L [T1]: x distance between front and rear wheel centres
  track: 0.443              # m, W [T1]: y distance between left and right wheel centres
  wheel_radius: 0.085       # m, R_w [T1]
  # m, the loaded wheel's effective rolling radius (ground travelled per radian of wheel turn under
  # the rover's own weight), which odometry and wheel-rate commands use: measured on the simulator's
  # flat ground at 1-4 rad/s (a test holds it to the model); on the real rover calibrate it by
  # driving a measured straight line.
  rolling_radius: 0.08425
  wheel_width: 0.060        # m, used only for drawing

chassis:
  mass: 1.267               # kg, m_R [T1]
  inertia:                  # kg m^2 about the centre of mass G [AS]
    {xx: 0.005611891, yy: 0.00437279, zz: 0.00838309, xy: 0.0, xz: 0.0, yz: 0.0}

bogie:
  # One bogie (swing arm) per side, hinged to the chassis about the body x axis; the lever
  # mechanism couples them so the left one turns by -phi when the right one turns by +phi.
  mass: 0.17374654767792122         # kg, m_SA [T1: 0.174]
  inertia:                          # kg m^2 about its centre of mass [AS]
    {xx: 9.2454e-05, yy: 0.00074029055, zz: 0.00069080801, xy: 2.0764e-07, xz: 0.0, yz: 1.10413e-06}
  arm_length: 0.11081344461055073   # m, l_SA [T1: 0.111] hinge to leg attachment
  inclination: 0.24117452059003577  # rad, Delta [T1: 13.818 deg]
  offset_x: 0.13330738              # m, d_SA [AS] x offset of each leg attachment from the hinge
  cm_distance: -0.004087            # m [AS] centre of mass along the arm from the hinge
  hinge_length: 0.10760629500669995   # m [AS] hinge1_len
  hinge_height: 0.026467050863038296  # m [AS] hinge1_height

modules:
  # Each leg is two modules joined by S-structure joints: tau_1 (bogie -> module 1) and
  # tau_2 (module 1 -> module 2). com is the centre of mass in the module frame [AS].
  module_1:
    length: 0.100                   # m, l_j1 [T1]
    mass: 0.07893120749713113       # kg, m_j1 [T1: 0.079]
    com: [0.0, 0.050808, 0.009641]
    inertia: {xx: 3.97567e-05, yy: 8.38321e-05, zz: 5.84776e-05, xy: 2.49e-08, xz: -3.729e-06, yz: -3.11e-08}
  module_2:
    length: 0.16939                 # m, l_j2 [T1: 0.169]
    mass: 0.39318251755457345       # kg, m_j2 [T1: 0.393]
    com: [0.06471, 0.1413, -0.01137]
    inertia: {xx: 3.97567e-05, yy: 8.38321e-05, zz: 5.84776e-05, xy: 2.49e-08, xz: -3.729e-06, yz: -3.11e-08}

wheel:
  mass: 0.2310231947892533          # kg, m_w [T1: 0.231]
  inertia: {xx: 0.0011087749, yy: 0.0006752718, zz: 0.0006752718, xy: 0.0, xz: 0.0, yz: 0.0}
  offset: [0.089, 0.167794, -0.03273]   # m, d_w (x, y, z) from the module-2 frame [T1, AS]

s_structure:
  # Lumped S-structure joint, paper eq. (1): M = -(2 M0 / pi) atan(f beta) - k beta - c_q beta_dot
  stiffness: 9.91          # N m/rad, k [T1]
  sharpness: 1.0e+4         # 1, f [T1]
  damping: 0.14            # N m s/rad, c_q [T1]
  # Preload M0 [N m] and its 1-sigma uncertainty per joint [T1]. Table 1 numbers legs j = 1..4;
  # the authors' simulator lists the same preloads scaled by 1.111 in the order fr, br, fl, bl,
  # and matching them value by value gives j1 = fr, j2 = fl, j3 = rl, j4 = rr.
  preload:
    fl: {tau_1: {m0: 2.096, sigma: 0.089}, tau_2: {m0: 1.221, sigma: 0.031}}
    fr: {tau_1: {m0: 1.924, sigma: 0.039}, tau_2: {m0: 1.336, sigma: 0.046}}
    rl: {tau_1: {m0: 1.725, sigma: 0.069}, tau_2: {m0: 1.480, sigma: 0.053}}
    rr: {tau_1: {m0: 2.048, sigma: 0.075}, tau_2: {m0: 1.117, sigma: 0.032}}

ground:
  # Kelvin-Voigt normal contact, paper eq. (7): F_n = k_g p^sigma + c_g p_dot [T1]
  stiffness: 1.0e+6         # N/m^sigma, k_g
  damping: 1.0e+2           # N s/m, c_g
  exponent: 1.8            # 1, sigma
  damping_depth: 1.0e-4    # m [AS]: c_g ramps from 0 to full over this penetration (no force jump at touchdown)
  gravity: 9.81            # m/s^2, g

friction:
  # Makkar friction coefficient, paper eq. (8), synthesised from these four [T1]
  mu_static: 0.3           # mu_s
  mu_kinetic: 0.2          # mu_k
  v_static: 5.5e-4         # m/s, v_s: stiction transition velocity
  v_kinetic: 2.0e-3        # m/s, v_k: friction transition velocity

motors:
  # DYNAMIXEL X-series motors behind the OpenCR: the model of each role (steer and drive may differ;
  # the driver refuses a motor whose pinged model number is not its role's), and each model's
  # envelope at the supply voltage. The driver holds each model's control table.
  steer: {model: XM430-W350}
  drive: {model: XM430-W350}
  models:
    XM430-W350:              # [XM]
      no_load_speed: 4.817   # rad/s (46 rpm at 12 V)
      stall_torque: 4.1      # N m at 12 V
      stall_current: 2.3     # A at stall torque, 12 V
    XM540-W270:              # [X5]
      no_load_speed: 3.1416  # rad/s (30 rpm at 12 V)
      stall_torque: 10.6     # N m at 12 V
      stall_current: 4.4     # A at stall torque, 12 V
  supply_voltage: 12.0     # V
  baudrate: 1000000        # bit/s on the Dynamixel bus
  # The drive motors' velocity loop, tuned for the loaded rover: at cruise the loop's integral
  # holds the duty that balances the back-EMF, and with the factory I gain (1920) it takes about
  # 0.7 s to unwind after a zero goal, so the wheels creep on; at 16000 they stop 0.14 s after it
  # (the simulated rover, flat ground, 2.4 rad/s; no ripple at cruise).
  drive_velocity_gains: {p: 100, i: 16000}
  # Per wheel: motor IDs, mirroring (+1 or -1: motor positive = joint positive times direction)
  # and the joint angle at motor centre position (offset, rad). The authors' firmware numbers
  # drives 1-4 and steers 5-8 in the order rr, fr, rl, fl.
  wheels:
    fl: {steer_id: 8, drive_id: 4, steer_direction: 1, drive_direction: 1, steer_offset: 0.0}
    fr: {steer_id: 6, drive_id: 2, steer_direction: 1, drive_direction: -1, steer_offset: 0.0}
    rl: {steer_id: 7, drive_id: 3, steer_direction: 1, drive_direction: 1, steer_offset: 0.0}
    rr: {steer_id: 5, drive_id: 1, steer_direction: 1, drive_direction: -1, steer_offset: 0.0}

steering:
  # Steering end-stops per wheel, rad, positive = wheel turned to the left (REP 103 yaw) [KL]
  limits:
    fl: {lower: -1.6057, upper: 0.5875}
    fr: {lower: -0.5875, upper: 1.6057}
    rl: {lower: -0.5875, upper: 1.6057}
    rr: {lower: -1.6057, upper: 0.5875}
  max_rate: 4.817          # rad/s, steer motor rate limit (no-load speed)
  max_wheel_rate: 4.817    # rad/s, drive motor rate limit (no-load speed)
  # rad/s^2, the drive motors' velocity profile (2.6 m/s^2 at the rim): wheels spin up without
  # slipping, and stop from top speed in 0.16 s
  max_wheel_acceleration: 30.0
