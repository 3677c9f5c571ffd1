# swingboard linkage design: the shipped default (swingboard_dynamics.default_config() equals this
# file; a unit test checks). Units SI; angles in keys ending _deg are degrees.
# Lengths: the paper's optimized AB/BC/CD/AD (section 3.1); CE = 200 mm as stated for the initial
# design (section 2.1; the optimized design does not restate it). The paper gives no masses: the
# mass model below is this project's documented assumption (docs/dynamics.md, "Mass model").
links:
  crank: 0.122            # AB, m
  coupler: 0.326          # BC, m
  rocker: 0.285           # CD, m
  ground: 0.375           # AD, m
  board_extension: 0.200  # CE, m (E on the rocker line beyond C)
ground_angle_deg: 0.0     # inclination of A->D above horizontal (the paper does not state it)
assembly: open            # open: rocker on the left of A->D (above it); crossed: mirror circuit
crank_speed_rad_s: 2.0    # the paper's 0.318 Hz
# Rocker angle (from the ground line) at which the board is neutral (board angle 0, lying flat).
# mid_swing = halfway between the two dead centres of THIS linkage; or a number in degrees.
board_neutral_rocker_angle_deg: mid_swing
gravity_m_s2: 9.80665
mass_model:
  links:                  # round rods spanning pin to pin (rocker: D to E); paper: 10 mm 6061
    crank: {material: aluminium_6061_t6, diameter: 0.010}
    coupler: {material: aluminium_6061_t6, diameter: 0.010}
    rocker: {material: aluminium_6061_t6, diameter: 0.010}
  board:                  # head-rest board with padding, on the rocker extension CE
    mass: 1.5             # kg
    distance: 0.385       # m from D along D->C (middle of CE)
    offset: 0.0           # m perpendicular, + left of D->C
    inertia: 0.012        # kg m^2 about its centre of mass (0.30 m plate: m L^2 / 12)
  load:                   # patient head: ~4.5 kg (about 6.5 % of a 70 kg adult)
    mass: 4.5
    distance: 0.40
    offset: 0.0
    inertia: 0.02         # kg m^2, about a 0.1 m-radius sphere
  counterweight: {mass: 0.0, distance: 0.10, angle_deg: 180.0}   # on the rocker; 180 = beyond D
  motor:                  # 400 W class AC servo (catalogue-typical values)
    rotor_inertia: 1.0e-4 # kg m^2 at the motor shaft
    rated_torque: 1.27    # N m
    peak_torque: 3.8      # N m
    max_speed_rpm: 3000.0
    rated_power_w: 400.0
  reducer:                # 10:1 planetary (the paper's ratio)
    ratio: 10.0
    efficiency: 0.9       # for motor sizing only
    inertia: 2.0e-5       # kg m^2 at the input shaft
    viscous_friction: 1.0e-4   # N m s/rad at the input shaft (x ratio^2 at the crank)
    coulomb_friction: 0.02     # N m no-load running torque at the input (x ratio at the crank)
  damping: {A: 0.02, B: 0.02, C: 0.02, D: 0.02}   # joint viscous damping, N m s/rad (eq. 16 + D)
  coulomb: {A: 0.01, B: 0.01, C: 0.01, D: 0.01}   # joint Coulomb friction (seals), N m
  friction_velocity_epsilon: 0.05                 # rad/s, tanh smoothing of sgn(qd) (keeps RK4 at 1 ms stable)
  spring: {stiffness: 0.0, free_rocker_angle_deg: null}   # torsional spring at D (null: neutral)
