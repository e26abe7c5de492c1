# pceslamd configuration: every key with its default (the output of `pceslamd --print-config`).
# Installed as /etc/pceslam/pceslamd.yaml. Change what you need; an unknown key, a wrong type or
# an out-of-range value stops the start with exit code 2 and names the line. Check a file with
# `pceslamd --check-config FILE`; override any key with `--set KEY=VALUE`.

source:
  # udp: live from the sensor; pcap: replay a capture file (udp|pcap)
  type: udp
  # seconds without a data packet before the sensor is said to be silent (a warning, the status state no_data) (real [0.1, 3600])
  silence_warn_s: 1
  udp:
    # IPv4 address to listen on; 0.0.0.0 also receives the sensor's broadcast (IPv4 address)
    bind: 0.0.0.0
    # UDP port of the data packets (0: any free port, for tests) (integer [0, 65535])
    data_port: 2368
    # UDP port of the position (GPS) packets (0: any free port) (integer [0, 65535])
    position_port: 8308
    # socket receive buffer asked of the kernel, bytes (integer [65536, 1073741824])
    receive_buffer_bytes: 16777216
    # sweeps that may wait for the pipeline; beyond, the older are dropped (sweep_behind) and it goes on with the newest; 16: never (integer [0, 16])
    max_waiting_sweeps: 1
  pcap:
    # capture file replayed when source.type is pcap (path)
    path: ""
    # replay speed: 1 as recorded, N times faster, 0 as fast as possible (real [0, 1000])
    rate: 1
    # start the capture over at its end (boolean)
    loop: false
  # pin the grabber thread to this CPU (0-based); -1: any (integer [-1, 1023])
  cpu: -1
  # SCHED_FIFO priority of the grabber thread; 0: normal scheduling (needs CAP_SYS_NICE, else a warning) (integer [0, 99])
  priority: 0

sensor:
  # sensor geometry; auto: from the packets' product byte and timing (auto|vlp16|vlp16_hires|hdl32e)
  model: auto
  # a sweep starts where the azimuth crosses this, degrees (sensor convention) (real [0, 360])
  cut_azimuth_deg: 0
  # returns closer than this are dropped, m (real [0, 1000])
  min_range_m: 0.4
  # returns farther than this are dropped, m (real [0, 1000])
  max_range_m: 130
  # packets held back to put reordered ones in place (each 1.33 ms of latency on a VLP-16; 0: none) (integer [0, 64])
  reorder_window: 0

pipeline:
  # none, batch or continuous: motion correction of the mapping features (none|batch|continuous)
  deskew: continuous
  features:
    # points either side for the smoothness (LOAM) (integer [1, 20])
    neighbours: 5
    # sub-regions per ring (integer [1, 64])
    sub_regions: 4
    # sweep-to-sweep: sharpest edges per sub-region (integer [0, 1000])
    edges_per_region: 8
    # sweep-to-sweep: flattest planes per sub-region (integer [0, 1000])
    planes_per_region: 16
    # sweep-to-map takes this many times more features (integer [1, 100])
    map_factor: 5
    # smoothness above which a point is an edge (real [0, 10])
    edge_threshold: 0.002
    # smoothness below which a point is planar (real [0, 10])
    plane_threshold: 0.001
    # closer points are ignored (the vehicle itself), m (real [0, 1000])
    min_range_m: 1
    # farther points are ignored, m (real [0, 1000])
    max_range_m: 100
    # relative depth jump that marks an occluded edge (real [0, 10])
    occlusion_ratio: 0.1
    # gap to a neighbour (relative to range) that marks a grazing beam (real [0, 10])
    parallel_ratio: 0.02
  sweep_to_sweep:
    # estimate the motion sweep to sweep (else constant velocity) (boolean)
    enabled: false
    # ring batches, solved in parallel (integer [1, 16])
    batches: 4
    # Levenberg-Marquardt iterations per batch (integer [1, 100])
    max_iterations: 12
    # nearest-neighbour distance limit, m (real [0.01, 100])
    max_correspondence_m: 1.5
    # initial LM damping (relative to the diagonal) (real [0, 1000000])
    lambda0: 0.001
    # a batch with fewer pairs says nothing (the prior stands) (integer [6, 100000])
    min_correspondences: 12
    # standard deviation of a point-to-plane or point-to-line distance between two sweeps, m (real [0.001, 10])
    residual_sigma_m: 0.03
    # Cauchy kernel width of the pairs, m (real [0.001, 10])
    kernel_m: 0.05
    # constant-velocity prior: standard deviation of a sweep's translation from the last one's, m (real [0.0001, 100])
    prior_sigma_m: 0.02
    # constant-velocity prior: standard deviation of a sweep's roll and pitch from the last one's, deg (real [0.0001, 180])
    prior_sigma_deg: 0.03
    # constant-velocity prior: standard deviation of a sweep's yaw from the last one's, deg (real [0.0001, 180])
    prior_sigma_yaw_deg: 0.3
    # a batch's roll and pitch error its normal matrix does not show (standard deviation), deg (real [0, 180])
    batch_sigma_deg: 0.3
    # a batch's yaw error its normal matrix does not show (standard deviation), deg (real [0, 180])
    batch_sigma_yaw_deg: 0.02
    # a batch's translation error its normal matrix does not show (standard deviation), m (real [0, 100])
    batch_sigma_m: 0.04
  mapping:
    # map points within this of the vehicle form the local map, m (real [1, 10000])
    local_radius_m: 80
    # map voxel filter: at most one point per voxel, m (real [0.01, 100])
    voxel_m: 0.5
    # registered points: at most one per voxel (0 = all), m (real [0, 100])
    source_voxel_m: 0.5
    # sweeps between crops of the map to the local radius (integer [1, 100000])
    downsample_every: 10
    # ICP iterations (integer [1, 1000])
    max_iterations: 25
    # ICP stops when the mean absolute residual is below this, m (real [0, 10])
    error_threshold_m: 0.001
    # ICP stops when the mean residual changes by less than this fraction (real [0, 1])
    min_error_change: 0.001
    # point-to-plane pairs farther apart are rejected, m (real [0.01, 100])
    max_correspondence_m: 1
    # how wrong the first prediction (standing still) may be, m (real [0, 100])
    initial_prediction_sigma_m: 1
    # ICP searches the map again once the estimate moved this far, m (real [0, 100])
    reassociate_m: 0.15
    # ... or turned this much since the last search, deg (real [0, 180])
    reassociate_deg: 0.75
    # until ICP first settles, only every n-th point is searched and used (1: all) (integer [1, 64])
    coarse_stride: 4
    # continuous deskew: how far the sweep's start may be from the last pose, m (real [1e-06, 100])
    continuity_sigma_m: 0.005
    # ... and how far turned from it, deg (real [1e-06, 180])
    continuity_sigma_deg: 0.01
    # map neighbourhoods less planar than this give no plane, m (real [0, 10])
    max_plane_rms_m: 0.1
    # map points per plane or line fit (integer [4, 8])
    normal_neighbours: 5
    # ICP normal-matrix eigenvalue below which a direction keeps the prediction (real [0, inf])
    degeneracy_eigenvalue: 50
    # search the next local map on its own thread (boolean)
    async_search: true
    # edge of the map's tiles (a fixed world grid), m (real [1, 600])
    tile_m: 50
    # tiles farther than this leave RAM (at least 1.2 local radii), m (real [1, 100000])
    ram_radius_m: 150
  tracking:
    # ICP pairs below which a registration is not taken (integer [3, 100000])
    min_pairs: 30
    # a registration pairing less of its points than this ratio of the recent registrations' share is not taken (real [0, 1])
    min_paired_ratio: 0.5
    # in a stored map, the first registration's share of points paired below which it is not taken (real [0, 1])
    min_stored_paired_share: 0.4
    # a registration farther than this from the prediction (plus 3 sigma) is not taken, m (real [0, 1000])
    max_jump_m: 2
    # ... or turned this much more than predicted (plus 3 sigma), deg (real [0, 180])
    max_jump_deg: 10
    # how fast the velocity may change unseen: the prediction's uncertainty grows by a t^2/2 over a gap, m/s^2 (real [0, 100])
    accel_mps2: 3
    # the same for the heading, deg/s^2 (real [0, 10000])
    yaw_accel_dps2: 20
    # a gap of more than two sweeps is bridged with the mean velocity over this much of the last sweeps, s (real [0, 60])
    velocity_window_s: 1
    # over a longer gap the heading turns on no further than over this, s (real [0, 3600])
    turn_hold_s: 1.5
    # after a gap, a registration with a mean residual over this many times the recent ones' is checked by a search around the prediction (the lower residual is taken) (real [1, 1000])
    doubt_error_ratio: 3
    # a registration whose mean residual is over this many times the recent ones' is not taken (real [1, 1000])
    max_error_ratio: 10
    # the residual gate is at least this, m (real [0, 100])
    min_error_gate_m: 0.1
    # the pose search covers 3 sigma of the prediction, at most this far, m (real [0, 1000])
    max_search_radius_m: 12
    # ... and headings this far either way at most, deg (real [0, 180])
    max_search_yaw_deg: 90
    # lost this long, the search in vain and the vehicle beyond its reach: a new map restarts from the dead-reckoned pose, s (real [0, 3600])
    restart_after_s: 3
    # while lost, a pose search at most this often (data time), s (real [0, 3600])
    search_interval_s: 1
    # the pose search's grid is coarsened to stay within this many starts (integer [1, 1000000])
    max_search_candidates: 150
  standstill:
    # a registration that shows no motion from where the sensor came to rest keeps that pose (boolean)
    enabled: true
    # chi-square bound (6 degrees of freedom) on the registration's distance from the resting pose (real [0, 1000])
    max_d2: 16.8
    # held only where the points would show a motion of this much in every direction, m (real [0, 10])
    resolution_m: 0.03
    # ... and a turn of this much, deg (real [0, 180])
    resolution_deg: 0.5
  sensor:
    # the sensor in the vehicle frame: forward of its origin (T_vehicle_sensor), m (real [-10, 10])
    mount_x_m: 0
    # ... left of it, m (real [-10, 10])
    mount_y_m: 0
    # ... above it (the vehicle frame's origin is on the ground), m (real [-10, 10])
    mount_z_m: 0
    # the sensor's roll on the vehicle (about x, first), deg (real [-180, 180])
    mount_roll_deg: 0
    # ... pitch (about y, second), deg (real [-90, 90])
    mount_pitch_deg: 0
    # ... yaw (about z, last), deg (real [-180, 180])
    mount_yaw_deg: 0
  gps:
    # fuse the GPS fixes in the pose graph (false: the poses are the odometry's) (boolean)
    fusion: true
    # the GPS antenna in the vehicle frame: forward of its origin, m (real [-10, 10])
    antenna_x_m: 0
    # ... left of it, m (real [-10, 10])
    antenna_y_m: 0
    # ... above it, m (real [-10, 10])
    antenna_z_m: 0
    # user equivalent range error: a fix's horizontal sigma per axis is HDOP times this, m (real [0.001, 100])
    uere_m: 1
    # HDOP of a fix whose sentence gives none (RMC alone) (real [0.1, 100])
    default_hdop: 2
    # a fix's vertical sigma over its horizontal one (real [0.1, 100])
    vertical_ratio: 2
    # share of a fix's error variance that is a slow bias (Gauss-Markov) (real [0, 0.99])
    correlated_share: 0.8
    # correlation time of that bias, s (real [0.1, 86400])
    correlation_s: 60
    # fixes with a larger HDOP are not used (real [0.1, 100])
    max_hdop: 10
    # fixes from fewer satellites are not used (integer [0, 64])
    min_satellites: 4
    # chi-square gate (3 degrees of freedom) on a fix against the graph's estimate (real [0.1, 1000000])
    gate_chi2: 16.27
    # this many gated fixes in a row that agree with one another are taken (the odometry drifted) (integer [1, 1000])
    rejoin_fixes: 5
    # a fix at the last fix's position while the odometry moved this far is a frozen receiver, m (real [0, 1000])
    frozen_motion_m: 1
    # the map frame's tilt from level, one sigma (refined by the GPS heights), deg (real [0.001, 90])
    map_tilt_sigma_deg: 3
    # the map is placed on the Earth once the fixes span this much, m (real [1, 100000])
    min_span_m: 50
    # no fix used for this long: the pose's status says it rests on the odometry, s (real [0.1, 3600])
    outage_s: 5
  backend:
    # a keyframe after this much travel, m (real [0.01, 1000])
    keyframe_m: 2
    # ... or this much turn, deg (real [0.01, 180])
    keyframe_deg: 10
    # ... or this much time, s (real [0.01, 3600])
    keyframe_s: 1
    # the odometry's heading drift, one sigma after 100 m travelled (a random walk), deg (real [0.0001, 180])
    drift_deg_per_100m: 0.1
    # ... and its roll's and pitch's, deg (real [0.0001, 180])
    tilt_drift_deg_per_100m: 0.1
    # a systematic tilt of the odometry per distance travelled (a common elevation error of the lasers), estimated with the poses: its prior's standard deviation (0: not estimated), deg (real [0, 180])
    tilt_rate_deg_per_100m: 1
    # the tilt rate is kept only when the graph tells it from zero: rate' C^-1 rate of its marginal covariance at least this (2 degrees of freedom; 11.8: 3 sigma; 0: always kept) (real [0, 1000])
    tilt_rate_gate_chi2: 11.8
    # an edge's translation sigma as a share of its length (independent between edges), % (real [0.001, 100])
    step_sigma_pct: 0.1
    # an edge's translation sigma at least, even standing, m (real [1e-06, 100])
    drift_floor_m: 0.01
    # ... and its rotation's, deg (real [1e-06, 180])
    drift_floor_deg: 0.02
    # the map's first metres of travel, registered against a map seen from about one place ..., m (real [0, 1000])
    young_map_m: 10
    # ... carry this much more tilt between their edges, one sigma (0: none), deg (real [0, 90])
    young_map_tilt_deg: 1
    # sigma of an ICP residual: a sweep's covariance is its square times the inverse normal matrix, m (real [1e-06, 10])
    icp_sigma_m: 0.03
    # a sweep's ICP covariance is capped at this (degenerate directions), m (real [0.001, 1000])
    max_icp_sigma_m: 10
    # the graph is solved over this much data time of keyframes after each fix, s (real [1, 1000000])
    window_s: 300
    # Ceres iterations per solve (integer [1, 1000])
    max_iterations: 20
    # close loops: a keyframe that finds a place driven before, verified by ICP, joins the two in the pose graph (boolean)
    loop_closure: true
    # a keyframe every this much travel keeps its points and place descriptor and is tried for a closure, m (real [0.1, 1000])
    loop_every_m: 5
    # a keyframe more recent than this is no closure candidate ..., s (real [0, 1000000])
    loop_min_age_s: 30
    # ... nor one fewer metres of travel back than this, m (real [0, 1000000])
    loop_min_travel_m: 50
    # the nearest keyframe within this plus 3 sigma of the graph's uncertainty between the two is a candidate, m (real [0, 1000])
    loop_radius_m: 5
    # Scan Context distance under which the best match is a candidate (0: same, 1: nothing alike) (real [0, 1])
    loop_descriptor_distance: 0.25
    # a candidate's registration searches positions at most this far from its guess, m (real [0, 100])
    loop_max_search_m: 8
    # a candidate's map: the loop keyframes within this much travel of it, m (real [0, 1000])
    loop_submap_m: 25
    # a closure pairs at least this share of the keyframe's points with the candidate's map ... (real [0, 1])
    loop_min_overlap: 0.5
    # ... with a mean residual of at most this, m (real [0, 10])
    loop_max_residual_m: 0.15
    # the RAM the kept keyframes' points and descriptors may take (about 4.5 MB per km); beyond it the oldest are let go and no loop closes against them, MB (real [1, 1000000])
    loop_memory_mb: 128
    # added to a closure's ICP sigma (its rotation's: this over 20 m), m (real [0, 10])
    loop_sigma_m: 0.05
  # pin the pipeline thread to this CPU (0-based); -1: any (integer [-1, 1023])
  cpu: -1
  # SCHED_FIFO priority of the pipeline thread; 0: normal scheduling (needs CAP_SYS_NICE, else a warning) (integer [0, 99])
  priority: 0

map:
  # the tiled map's directory (created); empty: $STATE_DIRECTORY/map under systemd, else RAM only (path)
  directory: ""
  # map: load the stored map and extend it; localize: localise in it, never change it (map|localize)
  mode: map
  # changed tiles are written to map.directory this often, s (real [0.05, 3600])
  save_period_s: 10
  # when a run that began the map stops, move the stored map to the back end's estimate (loops closed, GPS fused): the map localisation uses (boolean)
  correct_at_stop: true
  # with map.correct_at_stop, while the run goes on: the back end's estimate is kept with the map at the first save after each loop closure and at most this often otherwise, and a run killed before its stop has its map moved to it at the next start, s; 0: never (real [0, 3600])
  keep_corrections_s: 30
  # ... and kept again only when it moves some sweep (its sensor) this far from the estimate kept before, m (real [0, 100])
  keep_corrections_m: 0.05
  # publish the tiles on pceslam/map_tile (keyed, transient-local: late joiners get them all) (boolean)
  publish_tiles: true
  # changed tiles are published at most this often, s (real [0.05, 3600])
  publish_period_s: 2
  # rt/pceslam/map (PointCloud2 of the tiles near the vehicle) this often, s; 0: off (real [0, 3600])
  cloud_period_s: 0
  # where the vehicle starts in a stored map: x in the map frame, m (real [-10000000, 10000000])
  initial_x_m: 0
  # ... y, m (real [-10000000, 10000000])
  initial_y_m: 0
  # ... z, m (real [-100000, 100000])
  initial_z_m: 0
  # ... heading (about z, counter-clockwise from x), degrees (real [-360, 360])
  initial_yaw_deg: 0
  # > 0: the first sweep searches the map this far around the initial position, m (2 m grid) (real [0, 100])
  initial_search_radius_m: 0
  # > 0: ... and this far either way around the initial heading, degrees (15 degree steps; 180: all) (real [0, 180])
  initial_search_yaw_deg: 0
  # config: start at map.initial_*; gps: at a GPS fix, in a map that GPS placed on the Earth (the heading from the course when moving, else all searched; the config pose if no fix comes) (config|gps)
  initial_pose: config
  # map.initial_pose gps: sweeps wait this long (dropped: waiting_for_gps) for a fix while moving, then take any fix, else the config pose, s (real [0, 3600])
  gps_wait_s: 30
  # map.initial_pose gps: a fix's horizontal error per axis (1 sigma); the search covers 3 sigma of it and of the map's placement, at most 15 m, m (real [0.1, 100])
  gps_sigma_m: 1.5
  # the map's points written here (binary PCD) at shutdown; empty: not saved (path)
  save_pcd: ""
  # every published pose appended here (TUM format); empty: none (path)
  trajectory_tum: ""

gps:
  # a fix older than this makes the GPS state 'stale', s (real [0.1, 3600])
  max_fix_age_s: 2
  # while mapping a map GPS has not placed yet: fit the fixes to the trajectory and store where the map is on the Earth (boolean)
  georeference: true

dds:
  # DDS domain (integer [0, 232])
  domain_id: 0
  # DDS partition of every topic; empty: the default partition (string)
  partition: ""
  # network interface (name or address) DDS uses; empty: Cyclone's choice (string)
  interface: ""
  # unicast discovery peers (addresses); empty: multicast discovery (list)
  peers: []
  # iceoryx shared memory for local subscribers (needs iox-roudi; without it: a warning, network only) (boolean)
  shared_memory: false
  # extra Cyclone DDS XML applied after the settings above; empty: none (string)
  config_file: ""
  # the fused frame, the GPS-corrected map (rt/tf: its child is dds.odom_frame_id, the back end's correction) (string)
  frame_id: map
  # the odometry's frame (header.frame_id of pceslam/pose, rt/pceslam/odometry and rt/pceslam/map) (string)
  odom_frame_id: odom
  # the vehicle's frame (the poses' child_frame_id, rt/pceslam/fix's header.frame_id) (string)
  child_frame_id: base_link
  # the sensor's frame (rt/tf_static: the vehicle's child, by pipeline.sensor.mount_*) (string)
  sensor_frame_id: velodyne

logging:
  # least severe message logged (trace|debug|info|warn|error)
  level: info
  # also log to this rotating file (reopened on SIGHUP); empty: stderr only (path)
  file: ""
  # size at which the log file rotates, bytes (integer [4096, 1099511627776])
  file_max_bytes: 10485760
  # rotated log files kept (integer [1, 100])
  file_count: 3
  # seconds between status lines in the log (real [0.1, 3600])
  status_interval_s: 10
