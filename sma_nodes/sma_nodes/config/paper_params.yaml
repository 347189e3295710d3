# ROS 2 parameters of the rig's nodes for the paper's setup.
#   ros2 run sma_nodes plant_simulator --ros-args --params-file paper_params.yaml
# The section keys are the campaign config's (paper.yaml): one schema for the
# nodes and the offline campaign. force_limit 0.0 means no limit (ROS has no null);
# sensors.channels and actuators.dofs 0.0 mean today's layout (displacement and
# velocity sensors and an actuator on every mass); another is sensors.channels as text,
# "1:acceleration,2:acceleration,3:acceleration", and actuators.dofs a list, [3].
# A rig's nodes run in its namespace (default /rig): /**/NAME applies in every rig.
/**:
  ros__parameters:
    structure:
      dofs: 3
      mass: 1.0
      stiffness: 10.0
      damping_alpha: 0.0
      damping_beta: 0.05
      stiffness_std: 0.1
      scatter: per_trial
    sensors:
      rate_hz: 5.0
      process_noise: 0.005
      measurement_noise: 0.005
      noise_reference: open_loop_signal
      channels: 0.0
    actuators:
      dofs: 0.0
    trial:
      samples: 10000
      trials: 20
      seed: 2004
      excitation_std: 1.0
    control:
      target_stiffness_fraction: 0.05
      cases: [open_loop, full_state, position]
      force_limit: 0.0
      target_mass_factor: 1.0
      nearest_target: false
    identification:
      observer_order: 10
      hankel_rows: 60
      hankel_cols: 60
      validation_orders: [12, 16]
      era_method: minimal
      eigenvalue_tolerance: 0.05
      mac_threshold: 0.9
      residue_tolerance: 0.2
      cbsi: general
/**/plant_simulator:
  ros__parameters:
    mode: lockstep
    damage:
      spring: 3
      fraction: 0.0
/**/sma_controller:
  ros__parameters:
    use_sim_time: true  # the plant's /clock, as the graph campaign runs it
    mode: open_loop
    gain_source: parameter
/**/identifier:
  ros__parameters:
    use_sim_time: true
    reference_population: open_loop/healthy
    present_population: open_loop/damaged
    design_population: design
    design_mode: full_state
