# The layout study of docs/pod.md on a 5-DOF chain under per-trial scatter of the springs, a loss
# of spring 3:
#   sma-rig pod --config docs/pod/layout_study_5dof_per_trial.yaml --out out/pod_layouts_5dof_per_trial --jobs 2
# Every campaign (fraction, repeat) runs once per layout with the same seed (a paired comparison).
structure: {dofs: 5, mass: 1.0, stiffness: 10.0, damping_alpha: 0.0, damping_beta: 0.05,
            stiffness_std: 0.1, scatter: per_trial}
sensors: {rate_hz: 5.0, process_noise: 0.005, measurement_noise: 0.005}
trial: {samples: 2000, trials: 10, seed: 2004}
damage: {spring: 3, fraction: 0.005}
# the loops of issue 28 on every layout, targets as docs/pod/layout_study.yaml
control: {cases: [open_loop, every_channel], target_mass_factor: 2.0, nearest_target: true}
pod:
  # the scatter caps T: a 3-repeat pilot of 0.2 % to 12 % found the change from misses to hits
  # between 1 % and 4 % with every mass actuated, and up to 12 % or more with one actuator
  fractions:
    displacement_everywhere: {open_loop: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05], every_channel: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05]}
    accelerometers_everywhere: {open_loop: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05], every_channel: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05]}
    accelerometers_tip_actuator: {open_loop: [0.0, 0.01, 0.02, 0.03, 0.04, 0.06, 0.08, 0.1, 0.12, 0.16, 0.2], every_channel: [0.0, 0.01, 0.02, 0.03, 0.04, 0.06, 0.08, 0.1, 0.12, 0.16, 0.2]}
    accelerometers_base_actuator: {open_loop: [0.0, 0.01, 0.02, 0.03, 0.04, 0.06, 0.08, 0.1, 0.12, 0.16, 0.2], every_channel: [0.0, 0.01, 0.02, 0.03, 0.04, 0.06, 0.08, 0.1, 0.12, 0.16, 0.2]}
    mixed: {open_loop: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05], every_channel: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05]}
    sparse: {open_loop: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05], every_channel: [0.0, 0.0075, 0.01, 0.0125, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05]}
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
