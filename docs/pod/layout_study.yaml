# The layout study of docs/pod.md: which sensor/actuator layout finds and locates the smallest loss
# of spring 3 on the paper's 3-DOF chain (fixed structure, as docs/pod/fixed_grid.yaml):
#   sma-rig pod --config docs/pod/layout_study.yaml --out out/pod_layouts --jobs 2
# Every campaign (fraction, repeat) runs once per layout with the same seed (a paired comparison).
structure: {dofs: 3, mass: 1.0, stiffness: 10.0, damping_alpha: 0.0, damping_beta: 0.05,
            stiffness_std: 0.1, scatter: fixed}
sensors: {rate_hz: 5.0, process_noise: 0.005, measurement_noise: 0.005}
trial: {samples: 2000, trials: 10, seed: 2004}
damage: {spring: 3, fraction: 0.005}
# open_loop runs on every layout; the closed loops of any layout (every_channel,
# displacement_channels) may be added here once they exist: any case name works
control: {cases: [open_loop]}
pod:
  # one grid for every layout, placed wide (0.05 % to 1.2 %) to hold every layout's a90; the
  # per-layout form is {layout: {case: [...]}}, one entry per layout of pod.layouts
  fractions:
    open_loop: [0.0, 0.0005, 0.00075, 0.001, 0.0015, 0.002, 0.003, 0.004, 0.006, 0.008, 0.012]
  repeats: 10
  significance: 0.01
  link: auto
  scale: auto
  layouts:                   # each sets sensors.channels and/or actuators.dofs of the base
    displacement_everywhere: {}          # today's: z and z' on every mass, an actuator at each
    accelerometers_everywhere:
      sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration]]
    accelerometers_tip_actuator:
      sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration]]
      actuators.dofs: [3]
    accelerometers_base_actuator:
      sensors.channels: [[1, acceleration], [2, acceleration], [3, acceleration]]
      actuators.dofs: [1]
    mixed:                               # one of each kind, every mass sensed: identified in full
      sensors.channels: [[1, displacement], [2, acceleration], [3, velocity]]
    sparse:                              # mass 2 unsensed: only modal data, so left out (reported)
      sensors.channels: [[1, acceleration], [3, acceleration]]
