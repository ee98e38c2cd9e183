# Named configuration overlays (issue 10). load_config merges: defaults.yaml -> robot profile ->
# conditions -> the --config file -> --set. Choose them with robot.profile / sim.conditions, or with
# --robot-profile / --conditions on `zenav up` and `zenav bench`. docs/conditions.md and
# docs/scenarios.md give the source of every figure; where a figure is ours it says so.

robot_profiles:
  # The paper's Pioneer DX2 as the 0.5 m circle the benchmarks have always used (defaults.yaml).
  paper: {}

  # Adept MobileRobots Pioneer 3-DX. Datasheet: 455 x 381 mm, 195 mm wheels, 1.2 m/s, 300 deg/s.
  # ARIA p3dx parameters: RobotLengthFront 210 mm (the rest, 245 mm, behind the wheel axle),
  # DiffConvFactor 0.0056 (track = 2 / 0.0056 mm = 357 mm). ARCOS default accelerations 300 mm/s^2
  # and 100 deg/s^2 (as zenav/emulators/pioneer.py).
  pioneer3dx:
    robot:
      diameter: 0.620           # the circle's; with a footprint every figure comes from the polygon
      footprint: [[0.210, -0.1905], [0.210, 0.1905], [-0.245, 0.1905], [-0.245, -0.1905]]
      max_linear: 1.2
      max_angular: 5.24
      max_linear_accel: 0.3
      max_angular_accel: 1.75
      wheel_radius: 0.0975
      track: 0.357

  # Clearpath Jackal (J100). Outside 508 x 430 mm (Clearpath's spec, as the BARN challenge quotes it);
  # jackal_description: wheel radius 0.098 m, track 0.37559 m; jackal_control control.yaml: 2.0 m/s,
  # 4.0 rad/s, 20 m/s^2, 25 rad/s^2, and no min_velocity, which diff_drive_controller takes as -max: the
  # base reverses as fast (behavior only backs up as a recovery, at behavior.backoff_speed).
  jackal:
    robot:
      diameter: 0.666
      footprint: [[0.254, -0.215], [0.254, 0.215], [-0.254, 0.215], [-0.254, -0.215]]
      max_linear: 2.0
      min_linear: -2.0
      max_angular: 4.0
      max_linear_accel: 20.0
      max_angular_accel: 25.0
      wheel_radius: 0.098
      track: 0.37559
    sim:
      base: {latency: 0.02, time_constant: 0.05}   # ours: a 50 Hz controller (control.yaml publish_rate)
      # jackal_control robot_localization.yaml: the EKF fuses the IMU's yaw (imu0_config) with the wheels'
      # velocities. jackal_description jackal.gazebo (the BARN Jackal): hector IMU, headingDrift 0.005,
      # headingGaussianNoise 0.005 rad; read here as the bias's sigma and the noise's (with odometry on).
      odometry: {heading: imu, imu_heading_bias: 0.005, imu_heading_noise: 0.005}
      # Hokuyo UST-10LX: 25 ms per turn (40 Hz), 270 of 360 deg -> 19 ms sweep; latency ours (two turns)
      laser: {latency: 0.05, sweep_time: 0.019}

  # ROBOTIS TurtleBot3 Burger. turtlebot3_navigation costmap_common_params_burger.yaml footprint;
  # e-manual: 0.22 m/s, 2.84 rad/s, wheel radius 0.033 m, track 0.160 m; dwa_local_planner_params_burger:
  # acc_lim_x 2.5 m/s^2, acc_lim_theta 3.2 rad/s^2.
  turtlebot3:
    robot:
      diameter: 0.297
      footprint: [[0.041, -0.105], [0.041, 0.105], [-0.105, 0.105], [-0.105, -0.105]]
      max_linear: 0.22
      max_angular: 2.84
      max_linear_accel: 2.5
      max_angular_accel: 3.2
      wheel_radius: 0.033
      track: 0.160

  # Your own robot: give robot.footprint, the limits, wheel_radius and track in a --config file.
  custom: {}

conditions:
  # Today's world: every model off (defaults.yaml), pose = truth.
  ideal: {}

  # The hardware figures of defaults.yaml switched on (docs/conditions.md).
  realistic:
    sim:
      pose_source: noisy
      base: {enabled: true}
      odometry:
        enabled: true
        left_radius_error: 0.0005    # ours: radii 0.1 % apart (a 0.2 mm tyre mismatch on 195 mm wheels)
        right_radius_error: -0.0005
        track_error: 0.01            # ours: the effective track of pneumatic tyres is off by ~1 %
        alpha: [0.01, 0.0005, 0.005, 0.0005]   # ours, tuned to drift ~1-3 % over 10 m (docs)
      laser: {enabled: true, skew: true}
