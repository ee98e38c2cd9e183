# zenav configuration: every gain, threshold and limit, read the same way by every service.
#
# Services load this file, then the file given with --config (or ZENAV_CONFIG) on top of it: a user file
# only needs the keys it changes. Units are SI (m, s, rad). `zenav config` prints the merged result.

robot:
  diameter: 0.5               # m; the paper's Pioneer DX2 is treated as a 0.5 m circle
  max_linear: 0.5             # m/s forward limit (the paper's robot; MRPB's DWA uses 0.55)
  min_linear: 0.0             # m/s the base may be commanded backwards (<= 0); 0 = never. Controllers drive
                              #   forward; behavior backs up only as a recovery (behavior.backoff_*)
  max_angular: 1.5            # rad/s
  max_linear_accel: 1.0       # m/s^2, enforced by motor_bridge
  max_angular_accel: 3.0      # rad/s^2, enforced by motor_bridge
  profile: paper              # robot profile overlay from profiles.yaml: paper, pioneer3dx, jackal,
                              #   turtlebot3, custom (docs/scenarios.md lists the figures and sources)
  wheel_radius: 0.0975        # m; the Pioneer's 195 mm wheels (Pioneer 3-DX datasheet)
  track: 0.357                # m; 2 / DiffConvFactor (0.0056, ARIA's p3dx parameters)
  passage_heading: 15.0       # deg a footprint robot's heading may stray from its path in a passage (ours):
                              #   paths keep robot.lateral_radius from points, not the circumscribed radius;
                              #   the Jackal then needs 0.59 m, not 0.71 m (no effect on a circle)

motor_bridge:
  watchdog: 0.2               # s without cmd_vel (motor_bridge's receive clock; the base's time in
                              #   lockstep) before the base is stopped: two laser periods of 0.1 s, so the
                              #   stop goes out <= 250 ms after commands stop (ours; bench/bench_stops.py)
  backend: sim                # sim = publish base/cmd for sensor_sim; p2os = a Pioneer over serial/TCP
  max_command_age: 0.3        # s a cmd_vel's stamp may lag the base's latest time; older = stale, dropped
                              #   (a frozen behavior's backlog; 0.15 m at full speed; ours)
  max_future: 0.5             # s a cmd_vel's stamp may lead the base's latest time; more = dropped
  check_period: 0.01          # s between watchdog checks on the receive clock

collision_monitor:
  # motor_bridge's last check on every command, on the raw scan only (docs/security.md; modelled on Nav2's
  # collision monitor: stop / slowdown zones and a time-to-collision "approach"). Below behavior's own
  # margins, so it acts only when a command is wrong. All numbers ours.
  enabled: true
  stop_distance: 0.02         # m the footprint is swept in the travel direction for the stop zone
                              #   (behavior already stops at 0.05 m: this is a backstop, not a controller)
  slowdown_distance: 0.30     # m swept ahead for the slowdown zone
  slowdown_speed: 0.30        # m/s cap inside the slowdown zone (behavior is slower there already)
  time_before_collision: 0.6  # s the commanded arc must stay clear (longer if the base needs longer to brake
                              #   at robot.max_linear_accel); closer contact scales the command
                              #   down (0.3 m at 0.5 m/s, more than the 0.125 m braking at 1 m/s^2)
  min_points: 2               # scan points inside a zone before it counts (one can be noise)
  scan_timeout: 0.5           # s (receive clock) after which the last scan is no evidence: stop

local_map:
  resolution: 0.05            # m; one point is kept per cell of this grid (the paper's "few cm")
  size: 8.0                   # m; side of the square window around the robot
  memory: 4.0                 # s; points not re-seen by the laser fade after this long
  clear_margin: 0.10          # m; a point is seen through when a beam passes it by this much farther
                              #   (two cells: range noise and cell rounding never clear a real obstacle)
  clear_on_max_range: true    # a beam with no return (inf or >= range_max) clears up to range_max (here and in
                              #   the planner's learned layer);
                              #   false for lasers whose dropouts read as max range
  odom_wait: 0.5              # s (by stamps) to wait for odometry at a scan's stamp before using the latest
  max_stamp_lag: 2.0          # s a scan's stamp may lag odometry's latest; older ones are refused, counted
  max_stamp_lead: 1.0         # s it may lead; further ahead is refused (ours: 10 and 20 laser periods)

behavior:
  # Every gain and threshold of the five-behavior selector; docs/behavior.md explains each choice.
  controller: kang2008        # kang2008 = the paper's five-behavior selector; dwa = the baseline; vff, vfh,
                              #   eband = the paper's related methods (refs [4]-[6]; sections below)
  lookahead: 0.8              # m along the global path for GTM's target point (1.6 s at full speed)
  front_trigger: 2.0          # m from the robot's edge; an obstacle on the path closer starts FSTM (paper: 2 m);
                              #   also the horizon of the path check and of FSTM's goal direction
  fstm_release: 1.0           # m; ours: while FSTM steps aside onto its lateral axis (out of a trap), GTM takes over
                              #   only on a path clear this much beyond front_trigger (7b's wall 2.2 m ahead)
  front_width: 0.5            # m; width of the strip ahead whose nearest point is the "front distance"
                              #   (the robot's diameter: what it sweeps driving straight)
  stop_distance: 0.05         # m between the robot's edge and the obstacle ahead: v = 0 here
  slow_distance: 1.0          # m between the robot's edge and the obstacle ahead: full speed beyond
  escape_front: 0.3           # m; stopped by a point at its side with the target ahead, the robot turns on
                              #   the spot by the least angle (within turn_in_place, target kept ahead)
                              #   after which the front distance is this (ours: a few cycles of creeping)
  reaction_time: 0.35         # s from an obstacle's light to the base's first braking (ours: the realistic
                              #   laser's 0.1 s age + one 0.1 s cycle + the base's 0.05 s latency and 0.1 s
                              #   time constant); v also stays low enough to stop at robot.max_linear_accel
                              #   within the front distance: binds for a slow-braking base (the Pioneer's
                              #   0.3 m/s^2), never for the paper robot or the Jackal (docs/behavior.md)
  heading_gain: 2.0           # w = gain * heading error, clipped to max_angular
  turn_in_place: 1.0          # rad; heading errors above this turn on the spot before driving
  k1: 1.0                     # FSTM cost weight: |theta_goal - theta_gap|   (go where the goal is)
  k2: 0.5                     # FSTM cost weight: |theta_gap - 90 deg|       (prefer straight ahead)
  k3: 0.3                     # FSTM cost weight: |theta_gap - theta_previous| (keep the choice)
  cluster_distance: 0.55      # m; points closer than this share a cluster: no gap narrower than the
                              #   robot + 2 x min_margin can appear (0.45 m merges, 0.6 m separates)
  gap_range: 3.0              # m; FSTM looks for gaps among the points within this distance
  histogram_bins: 360         # bearings of the distance histogram FSTM clusters (1 deg each)
  wide_gap: 1.2               # m; a gap wider than this offers its two sides and the goal direction
                              #   (each a clearance inside its edges) instead of its centre only
  safety_margin: 0.10         # m added to the robot radius: the clearance FSTM's path aims for
  min_margin: 0.02            # m added to the robot radius: the least clearance accepted, in passages
                              #   the paper passes (0.6 m for the 0.5 m robot); also the GTM path check
  path_shift: 0.05            # m; a blocked global path that a shift across it by up to this clears is not
                              #   blocked, and GTM follows it shifted (ours: the localizer's median error
                              #   target, issue 12; the plan is in the map frame, the points in the robot's)
  adjust_iterations: 12       # most P_col/P_count bends per FSTM candidate before it is rejected
  cfm_threshold: 0.45         # m from the robot's centre to a lateral obstacle that starts CFM
  cfm_passage: 1.2            # m; CFM centres only between lateral points closer together than this
  cfm_lookahead: 0.5          # m ahead along the passage of CFM's target point P_c, and of the station where
                              #   CFM also reads the passage while the global path is clear (ours)
  cfm_release: 0.10           # m added to cfm_threshold while CFM is active (hysteresis)
  cfm_wall: 1.0               # m one side of a passage must run along it for CFM (a corridor); between
                              #   shorter obstacles (poles, door jambs) FSTM's gap centre steers (0: any)
  cfm_path_turn: 45.0         # deg; on a clear path CFM centres only in a passage running within this of the way
                              #   to GTM's target: where the plan turns out of it (a door off a corridor) GTM
                              #   takes the turn (ours: half a right angle; MRPB office01add_2 drove past its door)
  register_range: 3.0         # m; PRM sends the front obstacles within this distance to the planner
  hysteresis_cycles: 3        # cycles a new module must be wanted before the selector switches
  replan_timeout: 1.0         # s to wait for planner/replan
  wait_retry: 1.0             # s (by stamps) between PRM's/WM's calls to the planner
  trigger_on_front: false     # true: FSTM also starts on any local-map point within front_trigger in the
                              #   strip ahead, not only on the path; off: more switches and slower on the
                              #   paper suite (docs/behavior.md, "Measured")
  cfm_on_path: true           # CFM also centres the robot in a narrow passage while the global path is
                              #   clear (GTM -> CFM), not only from FSTM (docs/behavior.md, "Measured")
  clearance_stop: 0.0         # m of edge clearance to the nearest point ahead at which v falls to the floor
  clearance_full: 0.25        # m of edge clearance beyond which that point does not slow the robot (ours:
                              #   half a diameter; BARN train)
  clearance_speed: 0.5        # m/s kept at clearance_stop (ours): 5 cm per 10 Hz cycle, the least clearance
                              #   the behavior issue asks for. At or above max_linear the law does nothing: the
                              #   paper robot (0.5 m/s) is untouched (a floor of 0.2 m/s made 7c slower and no
                              #   safer under realistic); the 2 m/s Jackal slows to it (BARN train: a collision
                              #   fewer in 50 worlds; docs/behavior.md, section 3)
  turn_check: 0.3             # s of turning on the spot a footprint robot checks against the local map, on top
                              #   of the time its base takes to stop the turn (ours: a 10 Hz cycle plus the
                              #   base's lag); blocked both ways at 1, 1/2 and 1/4 of the rate = no turn
  oscillation_switches: 6     # more module switches than this within oscillation_window is an oscillation
  oscillation_window: 10.0    # s (by stamps)
  oscillation_factor: 3       # the debounce is multiplied by this while oscillating
  progress_time: 12.0         # s without progress_distance of progress toward the goal = a stall
  progress_distance: 0.3      # m
  loop_radius: 0.5            # m; back within this of a place it held after driving loop_travel, no closer to
  loop_travel: 0.0            #   the goal in straight line than then (by progress_distance), the robot has
                              #   gone round a loop: a stall the stall test misses, as each replan restarts
                              #   the path's measure; it takes the next recovery step, and past the last the
                              #   goal is FAILED ("circling"). 0 = off (the default: it cost the Pioneer 3 of
                              #   27 slow MRPB arrivals); 5.0 (ours: a lap round a room or a block) fails a
                              #   circling robot in 1-3 min instead of at the time limit (docs/behavior.md)
  backoff_distance: 0.25      # m backed straight up, the first recovery step, where the rear is clear on the
                              #   local map; only a robot with robot.min_linear < 0 backs up (ours, between
                              #   Nav2 BackUp's 0.15 m default and its 0.2-0.3 m examples: a Jackal's box
                              #   wedged beside a pole needs about its corner's overhang, 0.1 m, plus margin)
  backoff_speed: 0.1          # m/s backing up (ours; no faster than -robot.min_linear): 2.5 s, and 1 cm of
                              #   travel per 10 Hz cycle of the rear check
  recovery_turn_time: 3.0     # s of turning on the spot, the next recovery step (about a half turn)
  recovery_turn_rate: 0.7     # fraction of max_angular while turning

dwa:
  # The baseline controller (Fox, Burgard, Thrun 1997), selected with behavior.controller: dwa or
  # --controller dwa. Tuned on BARN train only; docs/benchmarks.md.
  arc_length: 1.5             # m of each arc that is checked (> the 0.125 m braking distance from 0.5 m/s
                              #   at 1 m/s^2, and about 3 BARN cells beyond it)
  arc_step: 0.05              # m between checked points of an arc (finer than a 0.15 m BARN pole)
  linear_samples: 9           # v samples across the window
  angular_samples: 21         # w samples across the window
  heading_weight: 1.0         # Fox's alpha: turn toward the target
  dist_weight: 0.6            # Fox's beta: prefer arcs that stay clear for long
  velocity_weight: 0.4        # Fox's gamma: drive fast
  dist_margin: 0.08           # m of edge clearance below which an arc counts as blocked for dist
  dist_cap: 1.0               # m of clear arc beyond which an arc is "clear enough"
  heading_time: 0.6           # s along the rollout where the heading term is evaluated
  lookahead: 1.2              # m along the global plan of the heading target
  period: 0.1                 # s; the control period until two stamps have been seen
  max_period: 0.5             # s; longer gaps between stamps (a pause) do not widen the window
  replan_period: 2.0          # s (stamps) between two replans
  stuck_time: 6.0             # s without 0.2 m of progress along the plan before replanning
  register_range: 3.0         # m; local-map points this close are sent to the planner
  points_range: 4.0           # m; local-map points farther than this are ignored by the rollouts
  min_linear: 0.0             # m/s, the lowest v sampled (as move_base DWA's min_vel_x): forward arcs only,
                              #   whatever the base allows (robot.min_linear); below 0 lets DWA reverse too

vff:
  # The Virtual Force Field (Borenstein and Koren 1989, the paper's ref. [4]), behavior.controller: vff.
  # docs/behavior.md, "Related methods". "B&K" = from the VFF paper; "ours" = chosen here.
  cell: 0.10                  # m; certainty-grid cell (B&K: 10 cm)
  window_cells: 33            # cells per side of the active window around the robot (B&K: 33 x 33)
  c_max: 15                   # highest certainty of a cell (B&K's histogram grid counts to 15); with our
                              #   5 cm local map a 10 cm cell holds at most 4 points
  f_cr: 0.02                  # repulsive force constant per certainty / m^2 (ours: a wall across the way
                              #   balances F_ct at about 0.7 m from the centre; B&K give no number)
  f_ct: 1.0                   # attractive force constant (only F_cr / F_ct matters)
  k_s: 2.0                    # rad/s per rad of the steering law w = K_s (delta - theta) (ours: as
                              #   behavior.heading_gain)
  lookahead: 0.8              # m along the plan of the target (as behavior.lookahead)
  points_range: 2.4           # m; local-map points beyond are outside the window anyway (half diagonal 2.33 m)

vfh:
  # VFH+ (Ulrich and Borenstein 1998; VFH is the paper's ref. [5]), behavior.controller: vfh.
  # "U&B" = from the VFH+ paper; "ours" = chosen here (U&B leave it to the sensor and robot).
  sectors: 72                 # polar histogram sectors (U&B: alpha = 5 deg)
  window: 2.0                 # m; radius of the active window (ours: the selector's 2 m front trigger)
  a: 5.0                      # magnitude constant of m = c*^2 (a - b d^2), b from a - b window^2 = 1 (ours)
  safety: 0.02                # m added to the robot radius for the enlargement r_rs (ours: behavior.min_margin,
                              #   so the paper's 0.6 m gaps stay open)
  tau_low: 4.0                # binary histogram: a sector below this is free (ours: its nearest enlarged
                              #   point beyond 1.0 m, as m = 5 - d^2)
  tau_high: 4.36              # binary histogram: a sector above this is blocked (ours: a point within 0.8 m)
  s_max: 16                   # sectors above which a valley is wide (U&B: 16)
  mu1: 5.0                    # cost weight, target direction (U&B: 5)
  mu2: 2.0                    # cost weight, the robot's heading (U&B: 2)
  mu3: 2.0                    # cost weight, the previous direction (U&B: 2; mu1 > mu2 + mu3: goal-oriented)
  h_m: 10.0                   # H^p ahead at which v would fall to 0 (original VFH's h_m; ours: 2 a, so a point
                              #   0.5 m ahead still leaves half speed)
  blocked_turn: 0.5           # fraction of max_angular turning on the spot when every sector is blocked (ours)
  lookahead: 0.8              # m along the plan of the target (as behavior.lookahead)
  points_range: 2.0           # m; = window

eband:
  # An elastic band (Quinlan and Khatib 1993, the paper's ref. [6]), behavior.controller: eband.
  # Q&K give the laws, not numbers: every value here is ours.
  band_length: 3.0            # m of plan ahead of the robot the band covers
  rho_max: 1.0                # m; bubbles are capped at this radius (free space beyond does not matter)
  rho_0: 0.3                  # m; bubbles smaller than this are pushed away from obstacles
  rho_min: 0.1                # m; least step radius, so a bubble in collision still moves out
  k_c: 1.0                    # contraction gain
  k_r: 5.0                    # repulsion gain per m below rho_0 (beats a sharp bend's contraction at rho 0.1 m)
  step: 0.1                   # a bubble moves step * rho * force per iteration
  grad_step: 0.05             # m; central-difference step of grad(rho) (one local-map cell)
  iterations: 8               # force updates per cycle
  overlap: 0.7                # neighbours must be closer than overlap * (rho_i + rho_j)
  min_spacing: 0.1            # m; closer bubbles are merged
  max_spacing: 0.5            # m; farther bubbles get one between (follows the plan's bends)
  lookahead: 0.8              # m along the band of the tracked point (as behavior.lookahead)
  points_range: 4.0           # m; local-map points beyond are ignored (as dwa.points_range)
  broken_time: 2.0            # s (stamps) a bubble stays in collision before the planner is asked for a path
  replan_period: 2.0          # s (stamps) between two replans (as dwa.replan_period)
  register_range: 3.0         # m; local-map points this close are sent to the planner (as dwa.register_range)

planner:
  resolution: 0.05            # m per cell of the planner's grid for primitive worlds
  inflation_margin: 0.0       # m added to robot.lateral_radius (a circle's radius; a footprint's half-sweep
                              # along its path): cells nearer than that are blocked. 0, because
                              # a 0.6 m door (the paper's narrowest passage) leaves its best cell centre
                              # only 0.25 m from a wall at 0.1 m cells (MRPB office01add): any hard margin
                              # closes it. The distance cost below keeps paths off walls instead.
  cost_distance: 0.6          # m from obstacles over which a distance cost is added (inflation layer)
  cost_weight: 2.0            # extra cost per cell at the inflated edge, falling linearly to 0
  replan_memory: 20.0         # s that obstacles registered by PRM stay in the replan layer
  allow_unknown: true         # plan through unknown (-1) cells, as Nav2's planners do by default: MRPB's
                              # partially_unknown maps put goals in unknown space. false = unknown is a wall
  landmarks: 8                # ALT landmarks for the A* heuristic (0 = octile only). Ours: with 8, MRPB plan
                              # p95 fell from 16.7 to 11.1 ms (back-to-back runs, loaded machine); each costs
                              # one Dijkstra over the map at startup (about 0.3 s per MRPB map, all 8)
  learn_from_laser: true      # an obstacle layer: what each scan shows occupied becomes a wall of the planner's
                              # learned layer, what it sees through is cleared (services/planner/core.py), so
                              # plans and replans avoid what the map does not show. On as in Nav2's bringup
                              # (global_costmap: static, obstacle and inflation layers); BARN: `map: none`
  learned_memory: 300.0       # s a learned cell stays a wall after it was last seen, unless a scan clears it
                              # first. Ours: walls found going round a block must outlive a lap (MRPB's
                              # livelocks took 1-3 min a lap); clearing, not the timer, removes what moved.
                              # BARN train (50 worlds, index % 4 == 0): the same runs with 10 s and 300 s
  learned_clear_margin: 0.10  # m; a beam clears a learned cell it passes this much beyond (at least one cell):
                              # local_map.clear_margin's two cells, for the same reason
  learned_map_tolerance: 0.15 # m; returns this close to the static map's obstacles are the map's, not learned
                              # (ours: the localizer's p99 error target, issue 12)
  centre_margin: 0.10         # m beyond the blocked distance within which the path is centred across by up to
                              # a cell (services/planner/core.py, "Centring"): a grid path in a door an even
                              # number of cells wide runs half a cell off its middle. Ours: behavior's
                              # safety_margin, the clearance FSTM aims for. 0 = off

sim:
  physics_rate: 50.0          # Hz; integration and collision checks of the virtual base
  lockstep_timeout: 2.0       # wall s to wait for the base/cmd answering a scan before stepping anyway
  conditions: ideal           # named overlay from profiles.yaml: ideal (every model off) or realistic;
                              #   zenav up / zenav bench pass --conditions (default realistic)
  pose_source: truth          # truth | noisy | odom | none (none: a localizer publishes pose)
  # Every model below is off here (the ideal world); profiles.yaml's `realistic` turns them on, and the
  # robot profiles give their own base figures. docs/conditions.md gives the sources.
  base:
    enabled: false            # false: the commanded (v, w) is the motion, at once
    latency: 0.05             # s; half the P2OS/ARCOS 100 ms server cycle (a command waits for it)
    time_constant: 0.1        # s; first-order wheel-speed response (ours: one server cycle)
    deadband: 0.01            # m/s of wheel speed below which the wheels do not turn (ours)
    accel_limits: true        # the wheels obey robot.max_linear_accel / max_angular_accel too
  odometry:
    enabled: false            # false: odom is the truth relative to the start
    period: 0.1               # s between encoder reports (ARCOS sends a SIP every 100 ms)
    left_radius_error: 0.0    # fraction; true radius = nominal x (1 + error)
    right_radius_error: 0.0
    track_error: 0.0          # fraction; true track = nominal x (1 + error)
    alpha: [0.0, 0.0, 0.0, 0.0]   # Thrun, Burgard, Fox ch. 5 odometry motion model, per report
    heading: wheels           # wheels | imu: the heading from an IMU fused in (an EKF trusting its yaw);
                              #   the wheels then give only the distance travelled
    imu_heading_bias: 0.0     # rad sigma of the IMU heading's per-run bias (heading: imu)
    imu_heading_noise: 0.0    # rad sigma per report (heading: imu)
  laser:
    enabled: false            # false: the scenario's noise and dropout, no latency
    latency: 0.1              # s from measurement (the scan's stamp) to delivery
    noise_floor: 0.01         # m sigma below noise_knee  (URG-04LX spec: +-10 mm, 60..1000 mm)
    noise_fraction: 0.01      # sigma / range beyond it     (URG-04LX spec: +-1 % of range, to 4 m)
    noise_knee: 1.0           # m
    dropout: 0.01             # probability that a beam returns nothing (NaN)
    max_range_returns: 0.0    # probability that a beam reads as no echo (inf); 0: the URG reports an
                              #   error code instead (a NaN, which is the dropout above)
    skew: false               # cast each part of the sweep from the pose at its own time
    sweep_time: 0.067         # s first to last beam: 240 of the URG's 360 deg at 100 ms per turn
  pose:                       # the `noisy` pose source: truth + per-run bias + noise, late
    rate: 50.0                # Hz (the Jackal's robot_localization EKF runs at 50 Hz)
    latency: 0.02             # s (ours; must leave latency + 1/rate <= the laser's latency)
    bias_xy: 0.02             # m sigma of the per-run bias (ours: AMCL-class map localisation)
    bias_yaw: 0.01            # rad
    noise_xy: 0.01            # m sigma per sample
    noise_yaw: 0.005          # rad
  base_watchdog: 0.3          # s (sim time) without base/cmd before the simulated base stops by itself, as
                              #   a Pioneer's firmware watchdog does (ARCOS: 2 s; ours shorter, behind
                              #   motor_bridge's 0.2 s, so a dead router or motor_bridge stops the robot)
  scan_outages: []            # fault injection: [[start, length], ...] s of sim time with no scan delivered
                              #   (the world goes on; e.g. --set 'sim.scan_outages=[[3.0, 1.0]]')

ros2_bridge:
  # ROS 2 over rmw_zenoh (docs/ros2.md). The ROS side is its own Zenoh session (--ros2-connect).
  domain_id: 0                # ROS_DOMAIN_ID of the ROS machine: the first chunk of every rmw_zenoh key
  namespace: ""               # ROS namespace of the bridge node and of relative topic names
  node_name: zenav            # the node `ros2 node list` shows
  stamps: wall                # wall = stamp ROS messages with the host clock when sent (RViz drops
                              #   messages far from its own clock); source = keep zenav's stamps
  cmd_vel_stamped: false      # base/cmd goes out as geometry_msgs/TwistStamped (Nav2's
                              #   enable_stamped_cmd_vel) instead of Twist
  goal_tolerance: 0.3         # m; RViz's 2D Goal Pose carries none
  latched_period: 2.0         # s; latched topics (map, footprint) are also re-sent this often, for
                              #   receivers whose history query missed our cache
  plain_keys: false           # true: also speak zenoh-bridge-ros2dds' plain keys (<plain_prefix>/<topic>,
                              #   raw CDR, no attachment) for users of that bridge
  plain_prefix: ros2          # first key chunk in plain mode; must differ from the robot namespace
  frames: {map: map, odom: odom, base: base_link, laser: laser}
  laser_pose: [0.0, 0.0, 0.0] # m, m, rad: where a ROS laser (subscribe.scan) sits in base_link; the bridge
                              #   does not read /tf_static, so give its base_link -> laser transform here
  # zenav -> ROS: one ROS topic per stream; "" turns it off. Relative names go under `namespace`
  # (/r1/scan with namespace /r1, as ROS nodes do); a leading / makes a name absolute.
  publish:
    scan: scan                # sensor_msgs/LaserScan
    odom: odom                # nav_msgs/Odometry
    local_map: local_map      # nav_msgs/OccupancyGrid (transient local)
    plan: plan                # nav_msgs/Path
    tf: tf                    # tf2_msgs/TFMessage: map->odom->base_link, base_link->laser
    footprint: footprint      # geometry_msgs/PolygonStamped (transient local)
    behavior: zenav/behavior  # std_msgs/String "MODULE: reason"
    cmd_vel: ""               # base/cmd as Twist/TwistStamped for a ROS base driver (opt-in: cmd_vel)
  # ROS -> zenav. There is deliberately no cmd_vel here: a ROS /cmd_vel never drives the base directly.
  subscribe:
    goal: goal_pose           # geometry_msgs/PoseStamped (RViz's 2D Goal Pose) -> goal
    initialpose: initialpose  # geometry_msgs/PoseWithCovarianceStamped -> initialpose
    scan: ""                  # a ROS laser driver's sensor_msgs/LaserScan -> scan (opt-in)
    odom: ""                  # a ROS base's nav_msgs/Odometry -> odom (opt-in)

localizer:
  # Monte Carlo localization (AMCL's method); docs/localizer.md compares every value with ROS 1 amcl and
  # Nav2 AMCL. ROS 1 / Nav2 defaults are in brackets.
  min_particles: 300          # KLD's floor [100 / 500]: 300 keeps 0.5 m cells of a 0.15 m cloud filled
  max_particles: 4000         # start of a tracking run (from an initial pose) [5000 / 2000]
  global_particles: 4000      # global localization's set, kept whole until it converges [AMCL: max_particles]
  kld_err: 0.05               # KLD's bound on the sampling error [0.01 / 0.05]
  kld_z: 0.99                 # KLD's normal quantile, used as AMCL uses it [0.99 / 0.99]
  bin_xy: 0.5                 # m; KLD histogram and clustering cell (AMCL's kd-tree: 0.5 m)
  bin_yaw: 0.1745             # rad (10 deg); KLD histogram heading cell (AMCL's kd-tree: 10 deg)
  resample_neff: 0.5          # resample when the effective sample size falls below this x N
                              #   [AMCL: every resample_interval = 2 / 1 updates]; we update more often
  update_min_d: 0.05          # m of travel before a filter update [0.2 / 0.25]: 0.05 m holds the 5 cm
                              #   median the issue asks for (one update per scan at 0.5 m/s, 10 Hz)
  update_min_a: 0.05          # rad of turn before a filter update [pi/6 / 0.2]
  alpha1: 0.05                # rotation noise from rotation [0.2 / 0.2]; ours are an odometry that
  alpha2: 0.02                #   drifts a few % (Pioneer class); see docs/localizer.md
  alpha3: 0.05                # translation noise from translation [0.2 / 0.2]
  alpha4: 0.02                # translation noise from rotation [0.2 / 0.2]
  max_beams: 60               # evenly spaced valid beams per update [30 / 60]
  min_beams: 10               # fewer valid beams than this: no update, odometry carries the pose
  z_hit: 0.9                  # weight of the Gaussian around the map's obstacles [0.95 / 0.5]
  z_rand: 0.1                 # weight of the uniform part (things the map does not show) [0.05 / 0.5]
  sigma_hit: 0.1              # m; the Gaussian's standard deviation [0.2 / 0.2]: maps are 0.05-0.1 m
  likelihood_max_dist: 2.0    # m; distances in the likelihood field are capped here [2.0 / 2.0]
  likelihood_gain: 1.0        # exponent on the scan's likelihood: < 1 tempers it, since neighbouring beams
                              #   are not independent (AMCL flattens with its sum of p^3 instead)
  global_likelihood_gain: 0.2 # the same during global localization: a particle 0.3 m / 15 deg from the
                              #   truth must outscore a look-alike place until the scans tell them apart
  global_search: true         # global localization draws its set from its first scan by correlative scan
                              #   matching over the map (Olson 2009) [AMCL: particles spread blind]; ours:
                              #   4000 blind particles miss the robot on a 1400 m^2 map
  global_search_step: 0.2     # m; position step of that search (ours: the true pose ranks in the top 100
                              #   of 2.5 M candidates on MRPB room02, office02, shopping_mall)
  global_search_headings: 72  # headings searched per position (5 deg)
  global_search_sigma: 0.3    # m; the search's likelihood is this wide, so poses a step off still score
  global_search_clearance: 0.1  # m; positions nearer a map obstacle than this are not searched
  do_beamskip: true           # leave out beams most particles disagree with [Nav2: false]: crowds,
                              #   furniture and PRM walls are not in the map
  beam_skip_distance: 0.5     # m [Nav2 0.5]
  beam_skip_threshold: 0.3    # a beam is used when this fraction of particles end it near the map [0.3]
  beam_skip_error_threshold: 0.9  # above this fraction of skipped beams, all beams are used [0.9]
  recovery: false             # inject random particles (Augmented MCL) while tracking [0 = off / off];
                              #   global localization always does
  alpha_slow: 0.001           # Augmented MCL's slow average [recovery_alpha_slow 0 = off; 0.001 suggested]
  alpha_fast: 0.1             # Augmented MCL's fast average [recovery_alpha_fast 0 = off; 0.1 suggested]
  init_std_xy: 0.5            # m; initial cloud around a given pose [initial_cov_xx 0.25 -> 0.5 m]
  init_std_yaw: 0.35          # rad (20 deg) [initial_cov_aa (pi/12)^2 -> 15 deg]; the tests start 20 deg off
  cluster_xy: 1.0             # m around the heaviest bin that count toward the estimate
  cluster_yaw: 0.5            # rad around the heaviest bin that count toward the estimate
  match_distance: 0.15        # m; a beam contradicts the map when its ray crosses a map obstacle more than
                              #   this before its end (it "saw through a wall"); people only shorten beams
  lost_match: 0.85            # mean fraction of uncontradicted beams below which the state is lost: on
                              #   the right pose >= 0.9 (crowds included), in the wrong room 0.5-0.8
  lost_time: 2.0              # s (stamps) over which the match is averaged
  lost_std_xy: 0.5            # m; a cluster wider than this is lost
  lost_std_yaw: 0.5           # rad; a cluster wider than this is lost
  lost_clear_time: 1.0        # s (stamps) the estimate must be good again before lost ends (ours: a spread
                              #   or cluster weight at a threshold flapped lost/tracking every few scans)
  converged_std_xy: 0.15      # m; global localization ends when the cluster is this tight ...
  converged_time: 1.0         # s (stamps) ... for this long (one scan can favour a look-alike place)
  odom_jump: 1.0              # m of odometry between two scans taken as a reset of odometry, not motion
  odom_wait: 0.5              # s (stamps) to wait for odometry at a scan's stamp before using the latest
  map_resolution: 0.05        # m per cell when the map is rasterized from a scenario's primitives
  learn_unknown: true         # ours [no AMCL option]: a map cell marked unknown that the laser hits in
                              #   learn_hits filter updates becomes an obstacle of the localizer's field.
                              #   MRPB's partially-unknown maps mark left-out walls unknown; where they are all
                              #   the laser sees, no beam is usable and odometry alone drifts 0.3-0.5 m
  learn_hits: 3               # filter updates (each at least update_min_d apart) that must hit the cell
  learn_std_xy: 0.1           # m; learn only while the cloud is this tight ...
  learn_std_yaw: 0.05         # rad (3 deg); ... and this (at 4 m, 3 deg is 0.2 m)
