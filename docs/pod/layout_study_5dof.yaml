# The layout study of docs/pod.md on a 5-DOF chain (fixed structure), a loss of spring 3:
#   sma-rig pod --config docs/pod/layout_study_5dof.yaml --out out/pod_layouts_5dof --jobs 2
# Every campaign (fraction, repeat) runs once per layout with the same seed (a paired comparison).
structure: {dofs: 5, mass: 1.0, stiffness: 10.0, damping_alpha: 0.0, damping_beta: 0.05,
            stiffness_std: 0.1, scatter: fixed}
sensors: {rate_hz: 5.0, process_noise: 0.005, measurement_noise: 0.005}
trial: {samples: 2000, trials: 10, seed: 2004}
damage: {spring: 3, fraction: 0.005}
# the loops of issue 28 on every layout, targets as docs/pod/layout_study.yaml
control: {cases: [open_loop, every_channel], target_mass_factor: 2.0, nearest_target: true}
pod:
  # per layout and loop: 0 and 9 even steps over [0.6, 2] x the a50 a 3-repeat pilot of a shared grid
  # (0.01 % to 2 %) showed; [0.3, 3] x a guess of 3 % (open loop) and 5 % (every_channel) for the one-
  # actuator layouts, which that pilot's 2 % barely found; and 1 % and 2 % in every grid, where the
  # localization of every layout and loop is compared
  fractions:
    displacement_everywhere:
      open_loop: [0.0, 0.0054, 0.00697, 0.00855, 0.01, 0.0101, 0.0117, 0.0133, 0.0148, 0.0164, 0.018, 0.02]
      every_channel: [0.0, 0.00078, 0.00101, 0.00123, 0.00146, 0.00169, 0.00192, 0.00214, 0.00237, 0.0026, 0.01, 0.02]
    accelerometers_everywhere:
      open_loop: [0.0, 0.0009, 0.00116, 0.00143, 0.00169, 0.00195, 0.00221, 0.00247, 0.00274, 0.003, 0.01, 0.02]
      every_channel: [0.0, 0.0042, 0.00542, 0.00665, 0.00788, 0.0091, 0.01, 0.0103, 0.0115, 0.0128, 0.014, 0.02]
    accelerometers_tip_actuator:
      open_loop: [0.0, 0.009, 0.01, 0.0191, 0.02, 0.0293, 0.0394, 0.0495, 0.0596, 0.0698, 0.0799, 0.09]
      every_channel: [0.0, 0.01, 0.015, 0.02, 0.0319, 0.0488, 0.0656, 0.0825, 0.0994, 0.116, 0.133, 0.15]
    accelerometers_base_actuator:
      open_loop: [0.0, 0.009, 0.01, 0.0191, 0.02, 0.0293, 0.0394, 0.0495, 0.0596, 0.0698, 0.0799, 0.09]
      every_channel: [0.0, 0.01, 0.015, 0.02, 0.0319, 0.0488, 0.0656, 0.0825, 0.0994, 0.116, 0.133, 0.15]
    mixed:
      open_loop: [0.0, 0.0021, 0.00271, 0.00332, 0.00394, 0.00455, 0.00516, 0.00577, 0.00639, 0.007, 0.01, 0.02]
      every_channel: [0.0, 0.0045, 0.00581, 0.00712, 0.00844, 0.00975, 0.01, 0.0111, 0.0124, 0.0137, 0.015, 0.02]
    sparse:                  # left out (modal data only); a grid all the same
      open_loop: [0.0, 0.0009, 0.00116, 0.00143, 0.00169, 0.00195, 0.00221, 0.00247, 0.00274, 0.003, 0.01, 0.02]
      every_channel: [0.0, 0.0042, 0.00542, 0.00665, 0.00788, 0.0091, 0.01, 0.0103, 0.0115, 0.0128, 0.014, 0.02]
  repeats: 10
  significance: 0.01
  link: auto
  scale: auto
  layouts:                   # each sets sensors.channels and/or actuators.dofs of the base
    displacement_everywhere: {}          # today's: z and z' on every mass, an actuator at each
    accelerometers_everywhere:
      sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration],
                         [4, acceleration], [5, acceleration]]
    accelerometers_tip_actuator:
      sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration],
                         [4, acceleration], [5, acceleration]]
      actuators.dofs: [5]
    accelerometers_base_actuator:
      sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration],
                         [4, acceleration], [5, acceleration]]
      actuators.dofs: [1]
    mixed:                               # every kind, every mass sensed: identified in full
      sensors.channels: [[1, displacement], [2, acceleration], [3, velocity],
                         [4, displacement], [5, acceleration]]
    sparse:                              # masses 2 and 4 unsensed: only modal data, left out
      sensors.channels: [[1, acceleration], [3, acceleration], [5, acceleration]]
