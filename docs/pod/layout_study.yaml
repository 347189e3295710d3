# The layout study of docs/pod.md: which sensor/actuator layout finds and locates the smallest loss
# of spring 3 on the paper's 3-DOF chain (fixed structure, as docs/pod/fixed_grid.yaml):
#   sma-rig pod --config docs/pod/layout_study.yaml --out out/pod_layouts --jobs 2
# Every campaign (fraction, repeat) runs once per layout with the same seed (a paired comparison).
structure: {dofs: 3, mass: 1.0, stiffness: 10.0, damping_alpha: 0.0, damping_beta: 0.05,
            stiffness_std: 0.1, scatter: fixed}
sensors: {rate_hz: 5.0, process_noise: 0.005, measurement_noise: 0.005}
trial: {samples: 2000, trials: 10, seed: 2004}
damage: {spring: 3, fraction: 0.005}
# the loops of issue 28 on every layout: open_loop and every_channel (SMA on every channel kind the
# layout has). every_channel targets 0.05 K and 0.224 D on the blocks where displacement and velocity
# channels are collocated with actuators (the least-squares nearest reachable where a layout cannot
# reach them: nearest_target), and 2 M where accelerometers are (target_mass_factor)
control: {cases: [open_loop, every_channel], target_mass_factor: 2.0, nearest_target: true}
pod:
  # per layout and loop: 0 and 9 even steps over [0.6, 2] x the a50 a 3-repeat pilot of a shared wide
  # grid (0.01 % to 1.2 %) showed (docs/pod.md, "The layout study"); the base actuator's open loop
  # moved up once (its first a90, 0.151 %, lay beyond that grid's 0.14 %); and 1 % in every grid,
  # the paper's loss, where the localization of every layout and loop is compared
  fractions:
    displacement_everywhere:
      open_loop: [0.0, 0.00102, 0.00132, 0.00161, 0.00191, 0.00221, 0.00251, 0.0028, 0.0031, 0.0034, 0.01]
      every_channel: [0.0, 0.00018, 0.000232, 0.000285, 0.000337, 0.00039, 0.000442, 0.000495, 0.000547, 0.0006, 0.01]
    accelerometers_everywhere:
      open_loop: [0.0, 0.00054, 0.000697, 0.000855, 0.00101, 0.00117, 0.00133, 0.00148, 0.00164, 0.0018, 0.01]
      every_channel: [0.0, 0.0015, 0.00194, 0.00237, 0.00281, 0.00325, 0.00369, 0.00413, 0.00456, 0.005, 0.01]
    accelerometers_tip_actuator:
      open_loop: [0.0, 0.00048, 0.00062, 0.00076, 0.0009, 0.00104, 0.00118, 0.00132, 0.00146, 0.0016, 0.01]
      every_channel: [0.0, 0.00132, 0.0017, 0.00209, 0.00248, 0.00286, 0.00325, 0.00363, 0.00401, 0.0044, 0.01]
    accelerometers_base_actuator:
      open_loop: [0.0, 0.0006, 0.000775, 0.00095, 0.00113, 0.0013, 0.00148, 0.00165, 0.00182, 0.002, 0.01]
      every_channel: [0.0, 0.0015, 0.00194, 0.00237, 0.00281, 0.00325, 0.00369, 0.00413, 0.00456, 0.005, 0.01]
    mixed:
      open_loop: [0.0, 0.00048, 0.00062, 0.00076, 0.0009, 0.00104, 0.00118, 0.00132, 0.00146, 0.0016, 0.01]
      every_channel: [0.0, 0.00132, 0.0017, 0.00209, 0.00248, 0.00286, 0.00325, 0.00363, 0.00401, 0.0044, 0.01]
    sparse:                  # left out (modal data only); a grid all the same
      open_loop: [0.0, 0.00054, 0.000697, 0.000855, 0.00101, 0.00117, 0.00133, 0.00148, 0.00164, 0.0018, 0.01]
      every_channel: [0.0, 0.0015, 0.00194, 0.00237, 0.00281, 0.00325, 0.00369, 0.00413, 0.00456, 0.005, 0.01]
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
