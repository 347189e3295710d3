# The layout study of docs/pod.md under the paper's per-trial scatter of the springs (as
# docs/pod/per_trial_grid.yaml): the 3-DOF chain, a loss of spring 3:
#   sma-rig pod --config docs/pod/layout_study_per_trial.yaml --out out/pod_layouts_per_trial --jobs 2
# Every campaign (fraction, repeat) runs once per layout with the same seed (a paired comparison).
structure: {dofs: 3, mass: 1.0, stiffness: 10.0, damping_alpha: 0.0, damping_beta: 0.05,
            stiffness_std: 0.1, scatter: per_trial}
sensors: {rate_hz: 5.0, process_noise: 0.005, measurement_noise: 0.005}
trial: {samples: 2000, trials: 10, seed: 2004}
damage: {spring: 3, fraction: 0.005}
# the loops of issue 28 on every layout: open_loop and every_channel (SMA on every channel kind the
# layout has). every_channel targets 0.05 K and 0.224 D on the blocks where displacement and velocity
# channels are collocated with actuators (the least-squares nearest reachable where a layout cannot
# reach them: nearest_target), and 2 M where accelerometers are (target_mass_factor)
control: {cases: [open_loop, every_channel], target_mass_factor: 2.0, nearest_target: true}
pod:
  # one grid for every layout and loop: the scatter caps T alike in all of them (a 3-repeat pilot of
  # 0.2 % to 12 % found every layout's and loop's change from misses to hits between 0.7 % and 3 %)
  fractions: [0.0, 0.005, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04]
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
