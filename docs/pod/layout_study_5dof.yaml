# The layout study of docs/pod.md on a 5-DOF chain (fixed structure), a loss of spring 3:
#   sma-rig pod --config docs/pod/layout_study_5dof.yaml --out out/pod_layouts_5dof --jobs 2
# Every campaign (fraction, repeat) runs once per layout with the same seed (a paired comparison).
structure: {dofs: 5, mass: 1.0, stiffness: 10.0, damping_alpha: 0.0, damping_beta: 0.05,
            stiffness_std: 0.1, scatter: fixed}
sensors: {rate_hz: 5.0, process_noise: 0.005, measurement_noise: 0.005}
trial: {samples: 2000, trials: 10, seed: 2004}
damage: {spring: 3, fraction: 0.005}
# open_loop runs on every layout; the closed loops of any layout (every_channel,
# displacement_channels) may be added here once they exist: any case name works
control: {cases: [open_loop]}
pod:
  # one grid for every layout, placed wide (0.05 % to 2 %), not from a measured a50
  fractions:
    open_loop: [0.0, 0.0005, 0.001, 0.0015, 0.002, 0.003, 0.004, 0.006, 0.008, 0.012, 0.02]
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
